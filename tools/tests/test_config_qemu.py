"""SAVE_CONFIG / LOAD_CONFIG on the board image in QEMU: the two-slot store
(hal/drivers/store.c) over the flash model on a .noinit RAM array
(hal/stm32f4/flash.c, PLUMB_BOARD_QEMU), driven with plumb-cmd over SLCAN:
a saved value comes back after a change and after a system reset (QMP),
an unsaved one does not.

Skipped when qemu-system-arm or build/board-qemu/plumb.elf is missing,
unless PLUMB_REQUIRE_QEMU=1."""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time

import pytest

from plumb_tools.cmd import SIM_KEY, format_key
from plumb_tools.qemu import DEFAULT_ELF, QEMU, BoardQemu

HAVE = shutil.which(QEMU) is not None and os.path.exists(os.environ.get("PLUMB_BOARD_ELF", DEFAULT_ELF))
if not HAVE and os.environ.get("PLUMB_REQUIRE_QEMU") == "1":
    pytest.fail("PLUMB_REQUIRE_QEMU=1 but qemu-system-arm or the board image is missing",
                pytrace=False)
pytestmark = pytest.mark.skipif(not HAVE, reason="needs qemu-system-arm and build/board-qemu/plumb.elf")


def qmp(path: str, command: str) -> None:
    """One QMP command (after the capabilities handshake)."""
    deadline = time.monotonic() + 10
    while True:
        try:
            s = socket.socket(socket.AF_UNIX)
            s.connect(path)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.02)
    f = s.makefile("rw")
    json.loads(f.readline())  # greeting
    for c in ("qmp_capabilities", command):
        f.write(json.dumps({"execute": c}) + "\n")
        f.flush()
        while True:  # skip asynchronous events
            r = json.loads(f.readline())
            if "return" in r or "error" in r:
                assert "error" not in r, r
                break
    s.close()


def test_config_survives_change_and_reset(tmp_path):
    sock = str(tmp_path / "qmp.sock")
    console = tmp_path / "console.log"
    with BoardQemu(elf=os.environ.get("PLUMB_BOARD_ELF"), console=str(console), connect=False,
                   extra_args=["-qmp", f"unix:{sock},server=on,wait=off"]) as q:
        url = f"socket://127.0.0.1:{q.port}"
        bindir = os.path.dirname(sys.executable)

        def cmd(*a):  # --key: the QEMU image's (issue 11, docs/security.md)
            r = subprocess.run([os.path.join(bindir, "plumb-cmd"), "--slcan", url,
                                "--key", format_key(SIM_KEY), *a],
                               capture_output=True, text=True, timeout=60)
            return r.returncode, r.stdout + r.stderr

        assert cmd("set", "telemetry_divider", "7")[0] == 0
        rc, out = cmd("save")
        assert rc == 0 and "ok: save" in out, out
        assert cmd("set", "telemetry_divider", "3")[0] == 0
        rc, out = cmd("load")
        assert rc == 0 and "ok: load" in out, out
        rc, out = cmd("get", "telemetry_divider")
        assert rc == 0 and "telemetry_divider = 7" in out, out
        assert cmd("set", "telemetry_divider", "4")[0] == 0  # not saved

        qmp(sock, "system_reset")
        deadline = time.monotonic() + 20
        while q.console_text().count("ADC:") < 2:  # the second boot banner
            assert time.monotonic() < deadline, q.console_text()
            time.sleep(0.02)
        rc, out = cmd("load")
        assert rc == 0 and "ok: load" in out, out
        rc, out = cmd("get", "telemetry_divider")
        assert rc == 0 and "telemetry_divider = 7" in out, out
        # a second save goes to the other slot and wins
        assert cmd("set", "telemetry_divider", "5")[0] == 0
        assert cmd("save")[0] == 0
        qmp(sock, "system_reset")
        deadline = time.monotonic() + 20
        while q.console_text().count("ADC:") < 3:
            assert time.monotonic() < deadline, q.console_text()
            time.sleep(0.02)
        assert cmd("load")[0] == 0
        rc, out = cmd("get", "telemetry_divider")
        assert rc == 0 and "telemetry_divider = 5" in out, out
