"""The telemetry tools and the CAN ecosystem on a real bus (vcan) against
the running simulator: plumb-log (its file replays through canplayer bit for
bit), plumb-monitor (shows what the simulator sent), plumb-plot, plumb-cmd
(every verb, every refusal's exit code), and candump | cantools decode,
cantools monitor, cantools plot on the same traffic. Skipped unless
PLUMB_CAN_IFACE names an interface that is up (tests/vm/run.sh). Every
listener is seen receiving (a probe frame in its output, or its socket in
the CAN core's lists) before the replay starts, and every wait after it is
for a condition (the last STATUS on the bus, the frames decoded), never a
fixed delay."""
from __future__ import annotations

import os
import sys
import shutil
import signal
import struct
import subprocess

import can
import pytest

from plumb_tools import gen
from plumb_tools.busio import dbc_protocol, fmt32, load_dbc
from plumb_tools.cmd import SIM_KEY, format_key

sys.path.insert(0, os.path.dirname(__file__))
from test_bus import (BIN, IFACE, LSB, PROBE_ID, Capture, can_bus, can_receivers,  # noqa: E402
                      end_leftovers, probe_until, start_sim, stop_sim, track, wait_for)

assert end_leftovers  # autouse here too: a failed test leaves nothing running

pytestmark = pytest.mark.skipif(
    not IFACE or not os.path.exists(f"/sys/class/net/{IFACE or 'none'}"),
    reason="needs PLUMB_CAN_IFACE (a vcan interface that is up); see tests/vm/run.sh")
ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "..")
DBC = os.path.join(ROOT, "tools", "plumb.dbc")


def tool(name, *args, **kw):
    return subprocess.run([os.path.join(BIN, name), *args], capture_output=True, text=True,
                          timeout=kw.pop("timeout", 600), **kw)


def bg(name, *args, stdout=subprocess.PIPE):
    return track(subprocess.Popen([os.path.join(BIN, name), *args], stdout=stdout,
                                  stderr=subprocess.PIPE, text=True))


def test_log_monitor_plot_and_the_ecosystem(tmp_path):
    rec = tmp_path / "rec.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "1.5", "--seed", "9"]) == 0
    sim = start_sim("--lockstep", "--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5",
                    "--window", "250", "--lsb-rad", str(LSB), "--rate-hz", "1000")
    # cantools monitor first: the emulated VM starts it slowly; its screen
    # ("Received: ...") is drawn once its bus is open
    mon_cm = None
    screen = tmp_path / "cm.txt"

    def screen_text():
        return screen.read_text(errors="replace") if screen.exists() else ""
    if shutil.which("script"):  # cantools monitor is curses: give it a pseudo-terminal
        mon_cm = track(subprocess.Popen(
            ["script", "-qfc", f"{BIN}/cantools monitor -i socketcan -c {IFACE} {DBC}", str(screen)],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            env={**os.environ, "TERM": "xterm", "COLUMNS": "160", "LINES": "50"},
            start_new_session=True))
        wait_for(lambda: "Received:" in screen_text(), "cantools monitor's screen", proc=mon_cm)
    log, csv = tmp_path / "run.log", tmp_path / "run.csv"
    logger = bg("plumb-log", "--can", IFACE, "-o", str(log), "--csv", str(csv))
    # plumb-log writes what it received every 0.2 s: a probe in the file
    probe_until(lambda: log.exists() and f"{PROBE_ID:03X}#" in log.read_text(),
                "plumb-log receiving", proc=logger)
    # plumb-monitor --headless prints only at the end: its socket in the CAN
    # core's receive lists says it receives (stopped by SIGINT, not by time)
    before = can_receivers()
    mon = bg("plumb-monitor", "--can", IFACE, "--headless", "--duration-s", "3600")
    wait_for(lambda: can_receivers() > before, "plumb-monitor's socket bound", proc=mon)
    # candump | cantools decode, as a user types it. cantools' output is a
    # file (block-buffered by Python): unbuffered, so that the probe and the
    # frames show up as they are decoded
    decoded = tmp_path / "decoded.txt"
    dec_out = open(decoded, "w")
    dump = track(subprocess.Popen(["candump", IFACE], stdout=subprocess.PIPE))
    pipe = track(subprocess.Popen([f"{BIN}/cantools", "decode", DBC], stdin=dump.stdout, stdout=dec_out,
                                  stderr=subprocess.PIPE, text=True,
                                  env={**os.environ, "PYTHONUNBUFFERED": "1"}))
    dump.stdout.close()
    probe_until(lambda: f"{PROBE_ID:03X}" in decoded.read_text(), "candump | cantools decode",
                proc=pipe)

    r = tool("plumb-replay", str(rec), "--can", IFACE, "--lsb-rad", str(LSB), "--wait-ack",
             "--ack-timeout", "60", "--no-progress", timeout=1800)
    assert r.returncode == 0, r.stderr
    # the counters after the last sample, on the bus: every listener's socket
    # holds that STATUS page now (each tool reads its socket dry on SIGINT)
    bus = can_bus([{"can_id": 0x300, "can_mask": 0x7FF}])
    try:
        wait_for(lambda: (m := bus.recv(timeout=0.2)) is not None and m.data[0] == 1 and
                 int.from_bytes(m.data[1:5], "little") == 1500,
                 "a STATUS page with samples_received = 1500")
    finally:
        bus.shutdown()
    logger.send_signal(signal.SIGINT)
    _, lerr = logger.communicate(timeout=300)
    assert logger.returncode == 0, lerr
    mon.send_signal(signal.SIGINT)
    mout, merr = mon.communicate(timeout=300)
    assert mon.returncode == 0, merr
    # cantools decodes a few hundred lines a second in the emulated VM: wait
    # until it has decoded an ESTIMATE and a HEARTBEAT (once a second)
    wait_for(lambda: "ESTIMATE(" in (t := decoded.read_text()) and "HEARTBEAT(" in t,
             "cantools decode printing ESTIMATE and HEARTBEAT", proc=pipe)
    if mon_cm is not None:  # curses output: words between cursor moves
        wait_for(lambda: any(w in screen_text() for w in ("ESTIMATE", "HEARTBEAT", "isr_load", "alpha_r")),
                 "cantools monitor showing plumb messages", proc=mon_cm)
    dump.send_signal(signal.SIGINT)  # cantools decode ends at the end of its input
    dump.wait(timeout=300)
    _, perr = pipe.communicate(timeout=600)
    dec_out.close()
    assert pipe.returncode == 0, perr
    if mon_cm is not None:
        os.killpg(mon_cm.pid, signal.SIGTERM)
        mon_cm.wait(timeout=60)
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
    dec = decoded.read_text()
    assert "ESTIMATE(" in dec and "alpha_r:" in dec and "HEARTBEAT(" in dec
    # cantools plot and plumb-plot on the plumb-log file
    with open(log) as f:
        r = subprocess.run([f"{BIN}/cantools", "plot", "-o", str(tmp_path / "cp.png"), DBC,
                            "ESTIMATE.alpha_r"], stdin=f, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "cp.png").stat().st_size > 5000
    r = tool("plumb-plot", str(log), "-o", str(tmp_path / "pp.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "pp.png").stat().st_size > 10000

    # the log replays through canplayer bit for bit
    cap = Capture([{"can_id": 0x000, "can_mask": 0x000}], path=str(tmp_path / "replayed.log"))
    # at the log's pace: as long as the recording took (on a busy machine, minutes)
    span = msgs[-1].timestamp - msgs[0].timestamp
    r = subprocess.run(["canplayer", "-I", str(log)], capture_output=True, text=True,
                       timeout=2 * span + 300)
    assert r.returncode == 0, r.stderr
    frames = cap.stop()  # the capture leaves the probe frames out: so does the comparison
    assert [(m.arbitration_id, bytes(m.data)) for m in frames] == \
           [(m.arbitration_id, bytes(m.data)) for m in msgs if m.arbitration_id != PROBE_ID]


def test_cmd_verbs_and_refusals(tmp_path):
    sim = start_sim("--lockstep", "--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5",
                    "--config-file", str(tmp_path / "plumb.cfg"))
    try:
        def cmd(*a, key=True):  # a generous RESPONSE timeout: the VM is slow (the last --timeout wins)
            # --key: the simulator's default key (issue 11: privileged verbs need it)
            r = tool("plumb-cmd", "--can", IFACE, "--timeout", "30",
                     *(["--key", format_key(SIM_KEY)] if key else []), *a)
            return r.returncode, r.stdout + r.stderr
        rc, out = cmd("version")
        v = "%d.%d" % dbc_protocol(load_dbc())
        assert rc == 0 and f"protocol {v} (DBC: {v})" in out and "firmware 0.1.0" in out
        assert cmd("set", "window", "300", key=False)[0] == 17  # LOCKED without the key
        rc, out = cmd("ping", "7")  # answered; no samples yet (lock-step, nothing replayed)
        assert rc == 7 and "node 0: ok: ping 7 -> 7\n" in out and "no samples" in out, out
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
        rc, out = cmd("--node", "9", "--timeout", "0.5", "ping")  # silent: a short wait will do
        assert rc == 3 and "silent" in out
        rc, out = cmd("set", "nope", "1")
        assert rc == 2
    finally:
        stop_sim(sim)
    r = tool("plumb-cmd", "--can", "nosuch0", "ping")
    assert r.returncode == 1 and "nosuch0 not found" in r.stderr


def test_link_and_every_python_can_way_to_the_simulator(tmp_path):
    """Issue 12: the simulator on vcan0 reached through python-can's own
    options (-i socketcan -c vcan0), its configuration ($CAN_INTERFACE,
    $CAN_CHANNEL) and plumb-link (--link, udp_multicast), with several
    tools on the link at once: a lock-step replay, plumb-log writing ASC
    and BLF (read back by python-can), plumb-cmd."""
    import random
    rec = tmp_path / "rec.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "0.2", "--seed", "4"]) == 0
    sim = start_sim("--lockstep", "--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5",
                    "--lsb-rad", str(LSB))
    group = f"239.74.{random.randrange(164, 255)}.{random.randrange(1, 255)}"
    lk = ["--link", "--link-group", group]
    link = bg("plumb-link", "--can", IFACE, "--link-group", group, stdout=subprocess.DEVNULL)
    try:
        def version(*a, env=None):  # (ping would add the lock-step simulator's "no samples")
            r = tool("plumb-cmd", *a, "--timeout", "30", "version",
                     env=None if env is None else {**os.environ, **env})
            return r.returncode, r.stdout + r.stderr
        rc, out = version("-i", "socketcan", "-c", IFACE)
        assert rc == 0 and out.startswith("node 0: firmware 0.1.0"), out
        assert version(env={"CAN_INTERFACE": "socketcan", "CAN_CHANNEL": IFACE})[0] == 0
        wait_for(lambda: version(*lk)[0] == 0, "plumb-cmd answered through plumb-link", proc=link)
        logs = {ext: tmp_path / f"run.{ext}" for ext in ("asc", "blf")}
        loggers = {ext: bg("plumb-log", *lk, "-o", str(p), "--duration-s", "0")
                   for ext, p in logs.items()}
        for ext, p in loggers.items():  # each one recording (its bus open) before the replay
            line = p.stderr.readline()
            assert "plumb-log: recording" in line, line + p.stderr.read()
        r = tool("plumb-replay", str(rec), *lk, "--lsb-rad", str(LSB), "--wait-ack",
                 "--ack-timeout", "60", "--no-progress")
        assert r.returncode == 0 and "200 samples sent" in r.stderr, r.stderr
        assert version(*lk)[0] == 0
        for ext, p in loggers.items():
            p.send_signal(signal.SIGINT)
            _, err = p.communicate(timeout=120)
            assert p.returncode == 0, err
        for ext, p in logs.items():
            frames = list(can.LogReader(str(p)))
            infos = [m for m in frames if m.arbitration_id == 0x220]
            assert len(infos) <= 200 and {0x040, 0x220, 0x300} <= {m.arbitration_id for m in frames}
    finally:
        link.send_signal(signal.SIGTERM)
        link.communicate(timeout=120)
        stop_sim(sim)
    assert link.returncode == 0


def test_node_number_at_run_time_scan_and_cantools_mask(tmp_path):
    """Issue 12 (multi-node): `set node 4` moves the simulator to node 4's
    identifiers (answered on the old one); `plumb-cmd scan` lists it with its
    versions; cantools decodes node 4's frames with the documented mask."""
    sim = start_sim("--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5",
                    "--config-file", str(tmp_path / "plumb.cfg"))
    try:
        def cmd(*a):
            r = tool("plumb-cmd", "--can", IFACE, "--timeout", "30", *a)
            return r.returncode, r.stdout + r.stderr
        rc, out = cmd("--key", format_key(SIM_KEY), "set", "node", "4")
        assert rc == 0 and "node = 4" in out and "warning" not in out, out  # LOCK to node 4
        for _ in range(5):  # a scan listens 2 s: on a loaded VM the answer can come later
            rc, out = cmd("scan", "2")
            if "node 4:" in out:
                break
        v = "%d.%d" % dbc_protocol(load_dbc())
        assert rc == 0 and out.startswith(f"node 4: firmware 0.1.0") and f"protocol {v}" in out, out
        assert "node 0:" not in out
        rc, out = cmd("--node", "4", "get", "node")
        assert rc == 0 and "node = 4" in out, out
        assert cmd("--node", "4", "--key", format_key(SIM_KEY), "save")[0] == 0
        # cantools with the mask that leaves the node number out
        dec = subprocess.run(f"candump -n 3 {IFACE},304:7FF | {BIN}/cantools decode -m 0x7F0 {DBC}",
                             shell=True, capture_output=True, text=True, timeout=120)
        assert dec.returncode == 0 and "STATUS(" in dec.stdout, dec.stdout + dec.stderr
    finally:
        stop_sim(sim)
