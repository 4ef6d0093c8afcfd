"""What every telemetry tool shares: the bus options (--can, --slcan,
--log, --node), opening them with clear errors, the DBC, and decoding
plumb frames for one node.

Errors a user can cause (interface missing, serial port absent, a log that
does not parse, a node that does not answer, a DBC that does not match the
firmware) raise ToolError, which the commands print in one line and turn
into their documented exit code, never a traceback.
"""
from __future__ import annotations

import argparse
import functools
import os
import re
import time
from dataclasses import dataclass, field

import cantools

from .hostsim import ROOT

DBC_PATH = os.path.join(ROOT, "tools", "plumb.dbc")
NODE_MAX = 15

EXIT_OK, EXIT_BUS, EXIT_USAGE, EXIT_SILENT, EXIT_MISMATCH = 0, 1, 2, 3, 4
# STATUS page 0 flags, in words by replacing '_' with ' '
HEALTH_FLAGS = ["stale_sample", "sensor_missing", "queue_overflow", "tx_overflow", "bus_error",
                "error_passive", "bus_off", "config_error", "clock_fault", "can_down", "diverged"]

# SCB->CFSR bits (ARMv7-M: MMFSR 0..7, BFSR 8..15, UFSR 16..31), for RESET_REPORT
CFSR_BITS = {0: "IACCVIOL", 1: "DACCVIOL", 3: "MUNSTKERR", 4: "MSTKERR", 5: "MLSPERR",
             7: "MMARVALID", 8: "IBUSERR", 9: "PRECISERR", 10: "IMPRECISERR", 11: "UNSTKERR",
             12: "STKERR", 13: "LSPERR", 15: "BFARVALID", 16: "UNDEFINSTR", 17: "INVSTATE",
             18: "INVPC", 19: "NOCP", 24: "UNALIGNED", 25: "DIVBYZERO"}


def cfsr_words(cfsr: int) -> str:
    """The set CFSR bits by name (unnamed ones as bitN), or 'none'."""
    names = [CFSR_BITS.get(b, f"bit{b}") for b in range(32) if cfsr >> b & 1]
    return " ".join(names) or "none"


class ToolError(Exception):
    """An expected failure: message for the user, exit code for the shell."""

    def __init__(self, message: str, code: int = EXIT_BUS):
        super().__init__(message)
        self.code = code


def add_bus_args(ap: argparse.ArgumentParser, log: bool = True, required: bool = True) -> None:
    g = ap.add_mutually_exclusive_group(required=required)
    g.add_argument("--can", metavar="IFACE", help="SocketCAN interface (vcan0, can0)")
    g.add_argument("--slcan", metavar="PORT",
                   help="SLCAN serial port (/dev/ttyUSB0, /dev/ttyACM0@115200) or "
                        "socket://HOST:PORT (the board in QEMU: plumb-qemu)")
    if log:
        g.add_argument("--log", metavar="FILE", help="candump log file (candump -l / -L format)")
    ap.add_argument("--node", type=int, default=0, metavar="N", help="node number 0..15 (default 0)")
    ap.add_argument("--dbc", default=DBC_PATH, help="the protocol's DBC (default tools/plumb.dbc)")


def check_node(n: int) -> int:
    if not 0 <= n <= NODE_MAX:
        raise ToolError(f"--node must be 0..{NODE_MAX}, not {n}", EXIT_USAGE)
    return n


def open_bus(args, receive_own_messages: bool = False):
    """A python-can Bus for --can or --slcan."""
    import can
    check_node(args.node)
    if os.environ.get("PLUMB_TEST_VIRTUAL_BUS") and getattr(args, "can", None):
        # tests: python-can's in-process virtual bus, channel = the --can name
        return can.Bus(interface="virtual", channel=args.can,
                       receive_own_messages=receive_own_messages)
    if getattr(args, "can", None):
        iface = args.can
        if not os.path.exists(f"/sys/class/net/{iface}"):
            raise ToolError(f"CAN interface {iface} not found (a virtual one: ip link add dev "
                            f"{iface} type vcan && ip link set up {iface})")
        try:
            with open(f"/sys/class/net/{iface}/operstate") as f:
                state = f.read().strip()
            with open(f"/sys/class/net/{iface}/flags") as f:
                up = int(f.read(), 16) & 1
        except OSError:
            state, up = "unknown", 1
        if not up:
            raise ToolError(f"CAN interface {iface} is down (ip link set up {iface})")
        try:
            bus = can.Bus(interface="socketcan", channel=iface,
                          receive_own_messages=receive_own_messages)
        except (OSError, can.CanError) as e:
            raise ToolError(f"cannot open {iface} ({state}): {e}") from e
        _big_receive_buffer(bus)
        return bus
    if getattr(args, "slcan", None):
        try:
            bus = slcan_bus_class()(channel=args.slcan, sleep_after_open=0.1)
        except Exception as e:  # pyserial raises its own, python-can wraps some
            raise ToolError(f"cannot open SLCAN port {args.slcan}: {e}") from e
        # open the channel once more: a device (or QEMU's socket) still settling
        # after the connection can miss the first "O"; a second one is harmless
        time.sleep(0.05)
        bus.open()
        return bus
    raise ToolError("give --can IFACE or --slcan PORT", EXIT_USAGE)


@functools.cache
def slcan_bus_class():
    """python-can's slcan interface, tolerant of a garbled link.

    python-can raises from recv() on a line it cannot parse: ValueError
    (tZZZ8..., bad hex), IndexError (t09, cut short) or, for bytes that are
    not UTF-8 (>= 0x80), CanOperationError while keeping those bytes in its
    buffer, so that every later line fails too. This subclass counts such a
    line in .garbled, drops it and goes on reading; a serial port or socket
    that fails (unplugged, QEMU gone) becomes a ToolError (EXIT_BUS), and
    closing it then is no error."""
    import can
    from can.interfaces.slcan import slcanBus

    class TolerantSlcanBus(slcanBus):
        garbled = 0

        def __init__(self, channel, **kwargs):
            self.port = channel
            super().__init__(channel, **kwargs)

        def _recv_internal(self, timeout):
            try:
                return super()._recv_internal(timeout)
            except (ValueError, IndexError):
                pass
            except can.CanOperationError as e:
                if not isinstance(e.__cause__, UnicodeDecodeError):
                    raise ToolError(f"SLCAN link {self.port}: {e.__cause__ or e}") from e
            self._buffer.clear()
            self.garbled += 1
            return None, False

        def _write(self, string):  # open, send, close
            try:
                super()._write(string)
            except can.CanOperationError as e:
                raise ToolError(f"SLCAN link {self.port}: {e.__cause__ or e}") from e

        def shutdown(self):
            try:
                super().shutdown()
            except (can.CanError, ToolError):  # the link is gone already ("C" not sent)
                try:
                    self.serialPortOrig.close()
                except Exception:
                    pass

    return TolerantSlcanBus


def garbled_text(bus) -> str:
    """'N garbled SLCAN lines skipped' ('' when none, or not SLCAN)."""
    n = getattr(bus, "garbled", 0)
    return f"{n} garbled SLCAN line{'s' if n != 1 else ''} skipped" if n else ""


def garbled_note(bus) -> str:
    """garbled_text in parentheses after a message, or ''."""
    t = garbled_text(bus)
    return f" ({t})" if t else ""


def _big_receive_buffer(bus, size: int = 16 << 20) -> None:
    """A deep socket buffer, so that a Python reader falling behind a burst
    (a slow machine, a full-rate board) catches up instead of losing frames
    (SO_RCVBUFFORCE needs CAP_NET_ADMIN; otherwise up to net.core.rmem_max)."""
    import socket
    sock = getattr(bus, "socket", None)
    if sock is None:
        return
    for opt in (33, socket.SO_RCVBUF):  # 33 = SO_RCVBUFFORCE
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, size)
            return
        except OSError:
            continue


def open_log(path: str):
    """The messages of a candump log, in order (python-can's reader)."""
    import can
    if not os.path.exists(path):
        raise ToolError(f"{path}: no such file")
    try:
        return list(can.LogReader(path))
    except Exception as e:
        raise ToolError(f"{path}: not a candump log: {e}") from e


def load_dbc(path: str = DBC_PATH):
    try:
        return cantools.database.load_file(path)
    except Exception as e:
        raise ToolError(f"{path}: cannot load the DBC: {e}", EXIT_USAGE) from e


def dbc_protocol(db) -> tuple[int, int]:
    """(major, minor) from the DBC's VERSION "plumb protocol M.N"."""
    m = re.search(r"(\d+)\.(\d+)", db.version or "")
    if not m:
        raise ToolError(f"the DBC's VERSION {db.version!r} names no protocol version", EXIT_USAGE)
    return int(m.group(1)), int(m.group(2))


def check_protocol(db, major: int, minor: int) -> None:
    want = dbc_protocol(db)
    if major != want[0]:
        raise ToolError(f"protocol mismatch: the firmware speaks {major}.{minor}, the DBC "
                        f"describes {want[0]}.{want[1]} (update the tools or the firmware)",
                        EXIT_MISMATCH)


@dataclass
class Decoded:
    name: str
    signals: dict
    timestamp: float


@dataclass
class Protocol:
    """Frames of one node, decoded with the DBC (identifier = base + node)."""
    db: object
    node: int = 0
    unknown: int = 0
    by_id: dict = field(default_factory=dict)

    def __post_init__(self):
        check_node(self.node)
        self.by_id = {m.frame_id + self.node: m for m in self.db.messages}

    def id(self, name: str) -> int:
        return self.db.get_message_by_name(name).frame_id + self.node

    def decode(self, msg) -> Decoded | None:
        m = self.by_id.get(msg.arbitration_id)
        if m is None or msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            self.unknown += 1
            return None
        try:
            sig = m.decode(bytes(msg.data), decode_choices=False)
        except Exception:
            self.unknown += 1
            return None
        return Decoded(m.name, sig, msg.timestamp)

    def encode(self, name: str, **signals):
        import can
        m = self.db.get_message_by_name(name)
        return can.Message(arbitration_id=m.frame_id + self.node, data=m.encode(signals),
                           is_extended_id=False)

    def choices(self, message: str, signal: str) -> dict[int, str]:
        s = self.db.get_message_by_name(message).get_signal_by_name(signal)
        return {int(k): str(v) for k, v in (s.choices or {}).items()}


def fmt32(v: float) -> str:
    """A float32 from the wire in its shortest form that reads back the same."""
    import numpy as np
    s = str(np.float32(v))
    return s[:-2] if s.endswith(".0") else s
