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
import sys
import tempfile
import time
from dataclasses import dataclass, field

import cantools

from . import __version__

# The DBC ships inside the package (plumb_tools/plumb.dbc: in the source
# tree a link to tools/plumb.dbc, in an installed package a copy); $PLUMB_DBC
# or --dbc name another.
DBC_PACKAGED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "plumb.dbc")
DBC_PATH = os.environ.get("PLUMB_DBC") or DBC_PACKAGED
NODE_MAX = 15
# plumb-link's default multicast group (python-can's udp_multicast interface)
LINK_GROUP = "239.74.163.2"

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


class _VersionAction(argparse.Action):
    """--version: the tools' version and the protocol of the DBC they use."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="print the version, the protocol version of the DBC and its path; exit"):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        path = getattr(namespace, "dbc", None) or DBC_PATH
        try:
            proto = "protocol %d.%d" % dbc_protocol(load_dbc(path))
        except ToolError as e:
            proto = f"no protocol: {e}"
        sys.stdout.write(f"{parser.prog} {tool_version()} ({proto}, DBC {path})\n")
        parser.exit(0)


def tool_version() -> str:
    """The installed package's version (importlib.metadata), else the source's."""
    try:
        from importlib.metadata import version
        return version("plumb-tools")
    except Exception:
        return __version__


def add_version(ap: argparse.ArgumentParser) -> None:
    """--version on a tool's parser."""
    ap.add_argument("--version", action=_VersionAction)


BUS_HELP = """bus: --can IFACE (SocketCAN), --slcan PORT (serial or socket://HOST:PORT),
--link (the link plumb-link shares, on --link-group), or any python-can interface with
-i INTERFACE -c CHANNEL [-b BITRATE] [--bus-kwargs K=V ...]; with none of these,
python-can's configuration ($CAN_INTERFACE, $CAN_CHANNEL, $CAN_CONFIG, or
~/can.conf, /etc/can.conf, ~/.can, ~/.canrc: see python-can's "Configuration")
names the bus. $PLUMB_NODE, $PLUMB_DBC and $PLUMB_LINK_GROUP set the defaults
of --node, --dbc and --link-group. docs/tools.md."""


def add_bus_args(ap: argparse.ArgumentParser, log: bool = True, required: bool = True) -> None:
    """The bus options every bus tool shares (BUS_HELP). `required` is
    checked when the bus is opened (python-can's configuration may name it)."""
    if BUS_HELP not in (ap.epilog or ""):  # where the bus comes from, in every bus tool's --help
        ap.epilog = (ap.epilog + "\n\n" if ap.epilog else "") + BUS_HELP
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--can", metavar="IFACE", help="SocketCAN interface (vcan0, can0)")
    g.add_argument("--slcan", metavar="PORT",
                   help="SLCAN serial port (/dev/ttyUSB0, /dev/ttyACM0@115200) or "
                        "socket://HOST:PORT (the board in QEMU: plumb-qemu); one program at a "
                        "time: share it with plumb-link")
    g.add_argument("--link", action="store_true",
                   help="the link plumb-link shares (python-can udp_multicast on --link-group)")
    if log:
        g.add_argument("--log", metavar="FILE",
                       help="a log file instead of a bus: every format python-can reads "
                            "(.log candump, .asc, .blf, .trc, .csv, .db)")
    ap.add_argument("--link-group", metavar="GROUP", default=os.environ.get("PLUMB_LINK_GROUP") or LINK_GROUP,
                    help=f"plumb-link's multicast group (default $PLUMB_LINK_GROUP or {LINK_GROUP})")
    import can.cli
    can.cli.add_bus_arguments(ap, group_title="any python-can interface (python-can's own options)")
    for act in ap._actions:  # the usage line names the option, the help lists the interfaces
        if act.dest == "interface" and act.choices:
            act.metavar = "INTERFACE"
            act.help = "python-can interface: " + ", ".join(sorted(act.choices)) + \
                " (default: python-can's configuration)"
    env_node = os.environ.get("PLUMB_NODE")
    try:
        node_default = int(env_node) if env_node else 0
    except ValueError:
        node_default = -1  # reported by check_node as a usage error
    ap.add_argument("--node", type=int, default=node_default, metavar="N",
                    help="node number 0..15 (default $PLUMB_NODE or 0)")
    ap.add_argument("--dbc", default=DBC_PATH,
                    help="the protocol's DBC (default $PLUMB_DBC or the one in the package)")
    add_version(ap)
    ap.set_defaults(_bus_required=required)


def check_node(n: int) -> int:
    if not 0 <= n <= NODE_MAX:
        src = " ($PLUMB_NODE)" if n == -1 and os.environ.get("PLUMB_NODE") else ""
        shown = os.environ.get("PLUMB_NODE") if src else n
        raise ToolError(f"--node must be 0..{NODE_MAX}, not {shown}{src}", EXIT_USAGE)
    return n


def bus_given(args) -> bool:
    """True when the command line names a bus (not only python-can's configuration)."""
    return any(getattr(args, k, None) for k in ("can", "slcan", "link", "interface", "channel"))


def bus_name(args) -> str:
    """The bus in words, for messages."""
    if getattr(args, "can", None):
        return args.can
    if getattr(args, "slcan", None):
        return f"SLCAN {args.slcan}"
    if getattr(args, "link", None):
        return f"plumb-link {args.link_group}"
    if getattr(args, "interface", None) or getattr(args, "channel", None):
        return f"{getattr(args, 'interface', None) or 'configured'} {getattr(args, 'channel', '')}".strip()
    return "the bus of python-can's configuration"


def _socketcan_checks(iface: str) -> str:
    """A missing or down interface as a ToolError that says how to fix it; else its state."""
    import socket
    if not hasattr(socket, "AF_CAN"):
        raise ToolError("this Python has no SocketCAN (not Linux): use --slcan, --link or "
                        "another python-can interface (-i)")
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
    return state


PYTHON_CAN_OPTS = ("interface", "channel", "bitrate", "fd", "data_bitrate", "timing", "bus_kwargs")


def open_bus(args, receive_own_messages: bool = False, can_filters=None, required=None):
    """A python-can Bus for the bus the options name (BUS_HELP). required
    (default: add_bus_args's): no bus named is a usage error; else None."""
    import can
    import can.cli
    check_node(args.node)
    shortcut = [o for o in ("can", "slcan", "link") if getattr(args, o, None)]
    extra = [o for o in PYTHON_CAN_OPTS if getattr(args, o, None) not in (None, False)]
    if shortcut and extra and not (shortcut == ["slcan"] and extra == ["bitrate"]):
        raise ToolError(f"--{shortcut[0]} names the bus already: python-can's "
                        f"{', '.join('--' + o.replace('_', '-') for o in extra)} go with -i "
                        f"INTERFACE (-b also with --slcan: the CAN bit rate the adapter sets)",
                        EXIT_USAGE)
    if os.environ.get("PLUMB_TEST_VIRTUAL_BUS") and getattr(args, "can", None):
        # tests: python-can's in-process virtual bus, channel = the --can name
        return can.Bus(interface="virtual", channel=args.can,
                       receive_own_messages=receive_own_messages, can_filters=can_filters)
    if getattr(args, "can", None):
        iface = args.can
        state = _socketcan_checks(iface)
        try:
            bus = can.Bus(interface="socketcan", channel=iface, can_filters=can_filters,
                          receive_own_messages=receive_own_messages)
        except (OSError, can.CanError) as e:
            raise ToolError(f"cannot open {iface} ({state}): {e}") from e
        _big_receive_buffer(bus)
        return bus
    if getattr(args, "slcan", None):
        lock = hold_link(args.slcan)
        try:
            bus = slcan_bus_class()(channel=args.slcan, sleep_after_open=0.1, can_filters=can_filters,
                                    bitrate=getattr(args, "bitrate", None))
        except Exception as e:  # pyserial raises its own, python-can wraps some
            lock.close()
            raise ToolError(f"cannot open SLCAN port {args.slcan}: {e}") from e
        bus.link_lock = lock
        _lock_serial(bus, args.slcan)
        # open the channel once more: a device (or QEMU's socket) still settling
        # after the connection can miss the first "O"; a second one is harmless
        time.sleep(0.05)
        bus.open()
        return bus
    if getattr(args, "link", None):
        try:
            return can.Bus(interface="udp_multicast", channel=args.link_group, can_filters=can_filters,
                           receive_own_messages=receive_own_messages)
        except ImportError as e:
            raise ToolError(f"--link needs python-can's udp_multicast extra (pip install "
                            f"msgpack): {e}") from e
        except (OSError, can.CanError) as e:
            raise ToolError(f"cannot join the link's group {args.link_group}: {e} (a multicast route "
                            f"is needed: docs/tools.md \"Sharing one link\")") from e
    # python-can's own options, or its configuration (file, $CAN_INTERFACE ...)
    try:
        config = can.util.load_config(config={k: v for k, v in (
            ("interface", getattr(args, "interface", None)),
            ("channel", getattr(args, "channel", None))) if v is not None})
    except can.CanInterfaceNotImplementedError:
        config = {}
    if not config.get("interface"):
        if required if required is not None else getattr(args, "_bus_required", True):
            raise ToolError("no bus: give --can IFACE, --slcan PORT, --link, or -i INTERFACE -c "
                            "CHANNEL (or name one in python-can's configuration)", EXIT_USAGE)
        return None
    if config["interface"] == "socketcan" and config.get("channel"):
        _socketcan_checks(str(config["channel"]))
    if config["interface"] == "slcan" and config.get("channel"):
        args.slcan = str(config["channel"])
        return open_bus(args, receive_own_messages, can_filters)
    try:
        return can.cli.create_bus_from_namespace(args, receive_own_messages=receive_own_messages,
                                                 can_filters=can_filters)
    except ImportError as e:
        raise ToolError(f"python-can's {config['interface']} interface needs a package this "
                        f"machine lacks: {e}") from e
    except Exception as e:  # each interface raises its own (create_bus_from_namespace wraps it)
        cause = e.__cause__ if isinstance(e, argparse.ArgumentError) and e.__cause__ else e
        if isinstance(cause, ImportError):
            raise ToolError(f"python-can's {config['interface']} interface needs a package this "
                            f"machine lacks: {cause}") from e
        raise ToolError(f"cannot open {bus_name(args)}: {cause}") from e


class LinkBusy(ToolError):
    pass


def _lock_dir() -> str:
    return os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()


def hold_link(port: str):
    """An exclusive lock on an SLCAN port among the plumb tools (the board's
    link serves one client; a second one would only see silence): the open
    lock file, to keep until the port is closed. Busy: LinkBusy, naming the
    holder."""
    import fcntl
    import hashlib
    port = port.split("@", 1)[0]  # /dev/ttyACM0@115200 is /dev/ttyACM0
    if os.path.exists(port):
        port = os.path.realpath(port)  # /dev/serial/by-id/... is the tty it links to
    name = re.sub(r"[^A-Za-z0-9]+", "_", port).strip("_")[:40]
    path = os.path.join(_lock_dir(), f"plumb-link-{name}-{hashlib.sha1(port.encode()).hexdigest()[:8]}.lock")
    try:
        f = open(path, "a+")
    except OSError as e:  # another user's file in a shared /tmp, a read-only folder
        raise ToolError(f"cannot take the lock of SLCAN link {port} ({path}: {e.strerror}); set "
                        f"$XDG_RUNTIME_DIR to a folder of your own") from e
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise LinkBusy(f"SLCAN link {port} is busy: held by {holder}; share it: plumb-link "
                       f"--slcan {port}, then use --link in every tool (docs/tools.md)")
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()} ({os.path.basename(sys.argv[0])})\n")
    f.flush()
    return f


def _lock_serial(bus, port: str) -> None:
    """Also lock a real serial device (TIOCEXCL-like flock, as pyserial's
    exclusive=True does) so that other programs see it busy."""
    import fcntl
    ser = getattr(bus, "serialPortOrig", None)
    fd = getattr(ser, "fd", None)
    if not isinstance(fd, int):
        return  # socket:// and other URL handlers: the lock file only
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        bus.shutdown()
        raise LinkBusy(f"SLCAN port {port} is busy: another program has it open exclusively")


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
            lock = getattr(self, "link_lock", None)
            if lock is not None:
                lock.close()
                self.link_lock = None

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
    """The messages of a CAN log in any format python-can reads (.log
    candump, .asc, .blf, .trc, .csv, .db, .mf4), in order: logio.open_log."""
    from . import logio
    return logio.open_log(path)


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
