"""plumb-link: share one board link among many tools.

The board's SLCAN link (a serial port, or QEMU's socket://) serves one
program at a time. plumb-link holds it and re-serves it on python-can's
`udp_multicast` interface: every frame from the board goes to the group,
every frame a tool sends to the group goes to the board. Each tool then
joins with `--link` (or `-i udp_multicast -c GROUP`), as many at once as
needed: plumb-monitor, plumb-log, plumb-cmd, plumb-replay. The tools see
each other's frames as on a real bus.

Any python-can bus can be the one shared (--can, -i/-c ...), SLCAN is the
usual one. A second program that opens the same SLCAN port is told it is
busy and by whom (docs/tools.md "Sharing one link").
"""
from __future__ import annotations

import argparse
import collections
import signal
import sys
import threading
import time

from .busio import (EXIT_USAGE, LINK_GROUP, ToolError, add_bus_args, bus_name, garbled_note,
                    open_bus)

EPILOG = f"""examples:
  plumb-qemu &                                   # the board image, SLCAN on socket://localhost:5555
  plumb-link --slcan socket://localhost:5555 &
  plumb-monitor --link &  plumb-log --link -o run.log &  plumb-cmd --link ping

  plumb-link --slcan /dev/ttyACM0 --link-group 239.74.163.9  # a second board: its own group
  plumb-monitor --link --link-group 239.74.163.9

The group is a multicast address (python-can's udp_multicast, IPv4 or
IPv6; default {LINK_GROUP}); the host needs a multicast route (any
interface up with one: a default route is enough). Frames cross the link
as they come; a frame the board's link cannot take is dropped by the board
and counted there (STATUS link_dropped), never queued here.

exit status: 0 stopped (Ctrl-C, SIGTERM: totals printed); 1 the bus could
not be opened, is busy, or failed while serving; 2 usage.
"""


class _Sent:
    """Frames sent to the group in the last few seconds (both threads)."""

    KEEP_S = 1.0

    def __init__(self):
        self.lock = threading.Lock()
        self.keys: dict = {}
        self.order: collections.deque = collections.deque()

    @staticmethod
    def key(msg):
        return (msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, bytes(msg.data))

    def add(self, msg):
        now = time.monotonic()
        k = self.key(msg)
        with self.lock:
            self.keys[k] = self.keys.get(k, 0) + 1
            self.order.append((now, k))
            while self.order and now - self.order[0][0] > self.KEEP_S:
                _, old = self.order.popleft()
                left = self.keys.get(old, 0) - 1
                if left > 0:
                    self.keys[old] = left
                else:
                    self.keys.pop(old, None)

    def take(self, msg) -> bool:
        k = self.key(msg)
        with self.lock:
            n = self.keys.get(k, 0)
            if n == 0:
                return False
            if n > 1:
                self.keys[k] = n - 1
            else:
                del self.keys[k]
            return True


class _Forward:
    """A python-can listener that sends what it hears on to another bus.

    The group hears its own datagrams (multicast loopback): what the link
    sends there is remembered in `sent` for a second (identifier and data:
    the receiving side stamps its own time), and the listener on the group
    drops a frame it finds there (else every frame from the bus would go
    back to it; a tool sending the very frame the bus sent within that
    second would lose it: the tools send commands and samples, which the
    nodes never send).
    fatal: an error of the bus listened to ends the link (the board's link
    failed); else (the group: a stray datagram that does not unpack) it is
    counted and the link goes on."""

    def __init__(self, to, halt: threading.Event, sent: "_Sent", mark: bool, fatal: bool):
        self.to, self.halt, self.sent, self.mark, self.fatal = to, halt, sent, mark, fatal
        self.frames = 0
        self.errors = 0   # frames the other side refused (a full queue): counted, not waited for
        self.strays = 0   # datagrams on the group that are not python-can frames
        self.failure: BaseException | None = None

    def __call__(self, msg):
        self.on_message_received(msg)

    def on_message_received(self, msg):
        if msg.is_error_frame:
            return
        if not self.mark and self.sent.take(msg):
            return  # our own frame, back from the group
        if self.mark:
            self.sent.add(msg)
        try:
            self.to.send(msg)
            self.frames += 1
        except Exception:
            self.errors += 1

    def on_error(self, exc: Exception) -> bool:
        if not self.fatal:
            self.strays += 1
            return True
        self.failure = exc
        self.halt.set()
        time.sleep(0.1)  # the notifier calls again until stopped: not a busy loop
        return True

    def stop(self):  # can.Listener: the notifier stopped
        pass


def main(argv=None, stop: threading.Event | None = None) -> int:
    """The command; `stop` (tests, in a thread): serve until it is set, no signal handlers."""
    ap = argparse.ArgumentParser(
        prog="plumb-link", description=__doc__.split("\n\n")[0].split(": ", 1)[1],
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ap, log=False)
    a = ap.parse_args(argv)
    if a.link:
        print("plumb-link: --link is what plumb-link serves; give the bus to share "
              "(--slcan PORT, --can IFACE, -i/-c)", file=sys.stderr)
        return EXIT_USAGE
    if getattr(a, "interface", None) == "udp_multicast":
        print("plumb-link: the bus to share cannot be udp_multicast (the link's own kind: it "
              "would forward the group into itself)", file=sys.stderr)
        return EXIT_USAGE
    import can
    try:
        up = open_bus(a)
    except ToolError as e:
        print(f"plumb-link: {e}", file=sys.stderr)
        return e.code
    try:
        down = can.Bus(interface="udp_multicast", channel=a.link_group, receive_own_messages=False)
    except Exception as e:
        up.shutdown()
        print(f"plumb-link: cannot serve on {a.link_group}: {e} (python-can's udp_multicast needs "
              f"msgpack and a multicast route)", file=sys.stderr)
        return 1
    own_stop = stop is None
    stop = stop or threading.Event()
    sent = _Sent()
    to_group = _Forward(down, stop, sent, mark=True, fatal=True)
    to_bus = _Forward(up, stop, sent, mark=False, fatal=False)
    notifiers = [can.Notifier(up, [to_group], timeout=0.1),
                 can.Notifier(down, [to_bus], timeout=0.1)]
    for sig in (signal.SIGINT, signal.SIGTERM):
        if own_stop:
            signal.signal(sig, lambda *_: stop.set())
    print(f"plumb-link: serving {bus_name(a)} on udp_multicast {a.link_group} (tools: --link"
          f"{'' if a.link_group == LINK_GROUP else ' --link-group ' + a.link_group})", file=sys.stderr,
          flush=True)
    t0 = time.monotonic()
    while not stop.wait(0.5):
        pass
    for n in notifiers:
        n.stop()
    failure = to_group.failure or to_bus.failure
    note = garbled_note(up)
    up.shutdown()
    down.shutdown()
    print(f"plumb-link: {to_group.frames} frames from the bus, {to_bus.frames} to it, "
          f"{to_group.errors + to_bus.errors} not forwarded, {to_bus.strays} stray datagrams, in "
          f"{time.monotonic() - t0:.1f} s{note}", file=sys.stderr)
    if failure is not None:
        print(f"plumb-link: {bus_name(a)} failed: {failure}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
