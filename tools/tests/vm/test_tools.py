"""The telemetry tools and the CAN ecosystem on a real bus (vcan) against
the running simulator: plumb-log (its file replays through canplayer bit for
bit), plumb-monitor (shows what the simulator sent), plumb-plot, plumb-cmd
(every verb, every refusal's exit code), and candump | cantools decode,
cantools monitor, cantools plot on the same traffic. Skipped unless
PLUMB_CAN_IFACE names an interface that is up (tests/vm/run.sh)."""
from __future__ import annotations

import os
import sys
import shutil
import signal
import struct
import subprocess
import time

import can
import pytest

from plumb_tools import gen
from plumb_tools.busio import fmt32

sys.path.insert(0, os.path.dirname(__file__))
from test_bus import BIN, IFACE, LSB, Capture, start_sim, stop_sim  # noqa: E402

pytestmark = pytest.mark.skipif(
    not IFACE or not os.path.exists(f"/sys/class/net/{IFACE or 'none'}"),
    reason="needs PLUMB_CAN_IFACE (a vcan interface that is up); see tests/vm/run.sh")
ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "..")
DBC = os.path.join(ROOT, "tools", "plumb.dbc")


def tool(name, *args, **kw):
    return subprocess.run([os.path.join(BIN, name), *args], capture_output=True, text=True,
                          timeout=kw.pop("timeout", 120), **kw)


def bg(name, *args, stdout=subprocess.PIPE):
    return subprocess.Popen([os.path.join(BIN, name), *args], stdout=stdout,
                            stderr=subprocess.PIPE, text=True)


def test_log_monitor_plot_and_the_ecosystem(tmp_path):
    rec = tmp_path / "rec.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "1.5", "--seed", "9"]) == 0
    sim = start_sim("--lockstep", "--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5",
                    "--window", "250", "--lsb-rad", str(LSB), "--rate-hz", "1000")
    # cantools monitor first: the emulated VM starts it slowly, so wait for
    # its screen before the other listeners start and the replay runs
    mon_cm = None
    if shutil.which("script"):  # cantools monitor is curses: give it a pseudo-terminal
        mon_cm = subprocess.Popen(["script", "-qfc", f"{BIN}/cantools monitor -i socketcan -c {IFACE} {DBC}",
                                   str(tmp_path / "cm.txt")], stdin=subprocess.PIPE,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  env={**os.environ, "TERM": "xterm", "COLUMNS": "160", "LINES": "50"},
                                  start_new_session=True)
        screen = tmp_path / "cm.txt"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (
                screen.exists() and "Received:" in screen.read_text(errors="replace")):
            time.sleep(0.5)
    log, csv = tmp_path / "run.log", tmp_path / "run.csv"
    logger = bg("plumb-log", "--can", IFACE, "-o", str(log), "--csv", str(csv))
    mon = bg("plumb-monitor", "--can", IFACE, "--headless", "--duration-s", "600")  # stopped by SIGINT
    decoded = open(tmp_path / "decoded.txt", "w")
    # candump | cantools decode, as a user types it (the first 400 frames:
    # cantools decodes a few hundred lines a second in the emulated VM)
    dump = subprocess.Popen(["candump", "-n", "400", IFACE], stdout=subprocess.PIPE)
    pipe = subprocess.Popen([f"{BIN}/cantools", "decode", DBC], stdin=dump.stdout, stdout=decoded,
                            stderr=subprocess.DEVNULL)
    dump.stdout.close()
    time.sleep(1.0)
    r = tool("plumb-replay", str(rec), "--can", IFACE, "--lsb-rad", str(LSB), "--wait-ack",
             "--no-progress", timeout=600)
    assert r.returncode == 0, r.stderr
    time.sleep(1.5)  # STATUS pages and a heartbeat after the last sample
    logger.send_signal(signal.SIGINT)
    _, lerr = logger.communicate(timeout=20)
    assert logger.returncode == 0, lerr
    mon.send_signal(signal.SIGINT)
    mout, merr = mon.communicate(timeout=60)
    dump.wait(timeout=60)
    pipe.wait(timeout=120)
    decoded.close()
    if mon_cm is not None:
        os.killpg(mon_cm.pid, signal.SIGTERM)
        mon_cm.wait(timeout=10)
    stop_sim(sim)

    # the log: whole lines, python-can reads it, the CSV has the decoded signals
    text = log.read_text()
    assert text.endswith("\n")
    msgs = list(can.LogReader(str(log)))
    est = [m for m in msgs if m.arbitration_id == 0x200]
    assert len(est) == 1500
    assert "ESTIMATE,alpha_r," in csv.read_text()
    # the monitor saw the same last estimate
    alpha_r = struct.unpack("<f", bytes(est[-1].data[0:4]))[0]
    assert f"alpha_r  {fmt32(alpha_r)} rad" in mout, mout
    assert "lsq / RUN" in mout and "received 1500" in mout
    # candump | cantools decode
    dec = (tmp_path / "decoded.txt").read_text()
    assert "ESTIMATE(" in dec and "alpha_r:" in dec and "HEARTBEAT(" in dec
    # cantools monitor showed plumb messages
    if mon_cm is not None:  # curses output: words between cursor moves
        screen = (tmp_path / "cm.txt").read_text(errors="replace")
        assert any(w in screen for w in ("ESTIMATE", "HEARTBEAT", "isr_load", "alpha_r")), screen[-2000:]
    # cantools plot and plumb-plot on the plumb-log file
    with open(log) as f:
        r = subprocess.run([f"{BIN}/cantools", "plot", "-o", str(tmp_path / "cp.png"), DBC,
                            "ESTIMATE.alpha_r"], stdin=f, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "cp.png").stat().st_size > 5000
    r = tool("plumb-plot", str(log), "-o", str(tmp_path / "pp.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "pp.png").stat().st_size > 10000

    # the log replays through canplayer bit for bit
    cap = Capture([{"can_id": 0x000, "can_mask": 0x000}], path=str(tmp_path / "replayed.log"))
    r = subprocess.run(["canplayer", "-I", str(log)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    frames = cap.stop()
    assert [(m.arbitration_id, bytes(m.data)) for m in frames] == \
           [(m.arbitration_id, bytes(m.data)) for m in msgs]


def test_cmd_verbs_and_refusals(tmp_path):
    sim = start_sim("--lockstep", "--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5",
                    "--config-file", str(tmp_path / "plumb.cfg"))
    try:
        def cmd(*a):
            r = tool("plumb-cmd", "--can", IFACE, *a)
            return r.returncode, r.stdout + r.stderr
        rc, out = cmd("version")
        assert rc == 0 and "protocol 1.0 (DBC: 1.0)" in out and "firmware 0.1.0" in out
        assert cmd("ping", "7") == (0, "node 0: ok: ping 7 -> 7\n")
        assert cmd("select", "adaline-q31")[0] == 0
        rc, out = cmd("get", "estimator")
        assert rc == 0 and "estimator = adaline-q31" in out
        assert cmd("set", "window", "300")[0] == 0
        assert "window = 300" in cmd("get", "window")[1]
        assert cmd("train-start")[0] == 0
        assert cmd("train-stop")[0] == 0
        assert cmd("reset")[0] == 0
        assert cmd("save")[0] == 0
        assert cmd("set", "window", "200")[0] == 0
        assert cmd("load")[0] == 0
        assert "window = 300" in cmd("get", "window")[1]
        rc, out = cmd("get", "--all")
        assert rc == 0 and "telemetry_divider = 1" in out
        rc, out = cmd("set", "mu", "2.5")
        assert rc == 13 and "OUT_OF_RANGE" in out
        rc, out = cmd("set", "window", "2")
        assert rc in (13, 15) and "window" in out
        assert cmd("select", "lsq")[0] == 0
        rc, out = cmd("train-start")
        assert rc == 15 and "REJECTED" in out
        rc, out = cmd("--node", "9", "--timeout", "0.5", "ping")
        assert rc == 3 and "silent" in out
        rc, out = cmd("set", "nope", "1")
        assert rc == 2
    finally:
        stop_sim(sim)
    r = tool("plumb-cmd", "--can", "nosuch0", "ping")
    assert r.returncode == 1 and "nosuch0 not found" in r.stderr
