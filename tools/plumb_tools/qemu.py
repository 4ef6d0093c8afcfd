"""Run the board image in QEMU (netduinoplus2, an STM32F405) with its SLCAN
link on a TCP socket, for python-can's ``slcan`` interface.

    plumb-qemu [--elf build/board-qemu/plumb.elf] [--port 5555]

The first USART (USART1, the board's SLCAN link) is QEMU's first -serial: a
TCP server on 127.0.0.1:PORT; the debug console (USART2) goes to stdout or a
file. Connect with ``can.Bus(interface="slcan",
channel="socket://127.0.0.1:PORT")`` or any plumb tool's ``--slcan`` option.
QEMU runs with ``-icount shift=0,sleep=off``: one instruction per virtual
nanosecond, deterministic.
"""
from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import time

from .busio import load_dbc
from .hostsim import ROOT

QEMU = "qemu-system-arm"
DEFAULT_ELF = os.path.join(ROOT, "build", "board-qemu", "plumb.elf")

# Names and numbers from the DBC, the protocol's one description.
_DB = load_dbc()


def _choices(message: str, signal: str) -> dict[int, str]:
    sig = _DB.get_message_by_name(message).get_signal_by_name(signal)
    return {int(k): str(v) for k, v in sig.choices.items()}


PARAMS = [n for _, n in sorted(_choices("COMMAND", "index").items())]
ESTIMATORS = [n for _, n in sorted(_choices("ESTIMATE_INFO", "estimator").items())]
OP = {n: k for k, n in _choices("COMMAND", "opcode").items()}
ID = {m.name: m.frame_id for m in _DB.messages}


def find_elf(explicit: str | None = None) -> str:
    path = explicit or os.environ.get("PLUMB_BOARD_ELF") or DEFAULT_ELF
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no board image; build it with "
                                "cmake --preset board-qemu && cmake --build build/board-qemu")
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class BoardQemu:
    """The image in QEMU; .bus is a python-can slcan Bus on its SLCAN link."""

    def __init__(self, elf: str | None = None, console: str | None = None, port: int | None = None,
                 connect: bool = True, extra_args: list[str] | None = None):
        if shutil.which(QEMU) is None:
            raise FileNotFoundError(f"{QEMU} not found (apt-get install qemu-system-arm)")
        self.elf = find_elf(elf)
        self.port = port or free_port()
        self.console = console
        self.proc = None
        self.bus = None
        self.connect = connect
        self.extra_args = list(extra_args or [])  # more QEMU options (e.g. -plugin)

    def __enter__(self):
        import can
        import tempfile
        if self.console is None:
            self._tmp = tempfile.TemporaryDirectory()
            self.console = os.path.join(self._tmp.name, "console.log")
        con = f"file:{self.console}"
        self.proc = subprocess.Popen(
            [QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
             "-icount", "shift=0,sleep=off", "-kernel", self.elf,
             "-serial", f"tcp:127.0.0.1:{self.port},server=on,wait=off", "-serial", con,
             *self.extra_args],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        # the board boots at once (wait=off); bytes it sends before a client
        # connects are dropped, and a client that connects later finds it up
        deadline = time.monotonic() + 20
        while "ADC:" not in self.console_text():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                err = self.proc.stderr.read().decode(errors="replace") if self.proc.stderr else ""
                self.close()
                raise RuntimeError(f"the board did not boot: {err.strip()} {self.console_text()!r}")
            time.sleep(0.02)
        if not self.connect:
            return self
        deadline = time.monotonic() + 20
        while True:
            try:
                self.bus = can.Bus(interface="slcan", channel=f"socket://127.0.0.1:{self.port}",
                                   sleep_after_open=0)
                break
            except Exception:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    err = self.proc.stderr.read().decode(errors="replace") if self.proc.stderr else ""
                    self.close()
                    raise RuntimeError(f"QEMU did not start: {err.strip()}")
                time.sleep(0.05)
        return self

    def sample_rate_hz(self) -> float:
        """The board's sample rate as its boot banner states it ("sample rate
        NUM/DEN Hz": the ADC's exact rate, hal/stm32f4/sample_clock.h)."""
        import re
        m = re.search(r"sample rate (\d+)/(\d+) Hz", self.console_text())
        if m is None:
            raise RuntimeError(f"no sample rate in the boot banner: {self.console_text()!r}")
        return int(m.group(1)) / int(m.group(2))

    def console_text(self) -> str:
        try:
            with open(self.console, errors="replace") as f:
                return f.read()
        except OSError:
            return ""

    def close(self):
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except Exception:
                pass
            self.bus = None
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            self.proc = None

    def __exit__(self, *exc):
        self.close()


def command(bus, opcode: str, index: int = 0, value: float = 0.0, node: int = 0,
            timeout: float = 10.0):
    """Send a COMMAND, wait for its RESPONSE: (result, value) (plumb-cmd's Node)."""
    from .busio import Protocol
    from .cmd import Node
    return Node(bus, Protocol(_DB, node), timeout).command(opcode, index, value)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="plumb-qemu",
        description="Run the plumb board image in QEMU (netduinoplus2) with its SLCAN link "
                    "on a TCP port, until interrupted.",
        epilog="example:\n  plumb-qemu --port 5555 &\n"
               "  python -c \"import can; b = can.Bus(interface='slcan', "
               "channel='socket://127.0.0.1:5555'); print(b.recv(2))\"",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--elf", help=f"image (default {os.path.relpath(DEFAULT_ELF)})")
    ap.add_argument("--port", type=int, default=5555, help="TCP port of the SLCAN link")
    from .busio import add_version
    add_version(ap)
    a = ap.parse_args(argv)
    try:
        elf = find_elf(a.elf)
    except FileNotFoundError as e:
        print(f"plumb-qemu: {e}", file=sys.stderr)
        return 1
    if shutil.which(QEMU) is None:
        print(f"plumb-qemu: {QEMU} not found (apt-get install qemu-system-arm)", file=sys.stderr)
        return 1
    print(f"plumb-qemu: SLCAN on socket://127.0.0.1:{a.port}; console below", file=sys.stderr)
    try:
        return subprocess.call([QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                                "-icount", "shift=0,sleep=off", "-kernel", elf, "-serial",
                                f"tcp:127.0.0.1:{a.port},server=on,wait=off", "-serial", "stdio"])
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
