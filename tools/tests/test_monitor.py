"""plumb-monitor's view from a candump log of plumb traffic (headless), the
textual UI driven by its pilot (keys), and unknown frames counted."""
from __future__ import annotations

import asyncio
import os
import time

import can
import pytest

from plumb_tools import monitor
from plumb_tools.busio import dbc_protocol, load_dbc
from plumb_tools.log import candump_line

DB = load_dbc()
VERSION = dbc_protocol(DB)


def enc(name, node=0, **sig):
    m = DB.get_message_by_name(name)
    full = {s.name: 0 for s in m.signals}
    full.update(sig)
    if name in ("STATUS", "RESET_REPORT"):
        page = full["page"]
        full = {k: v for k, v in full.items() if k == "page" or
                m.get_signal_by_name(k).multiplexer_ids in (None, [page])}
    return m.frame_id + node, m.encode(full, strict=False)


def write_log(path, node=0):
    lines = []
    t = 1700000000.0
    major, minor = VERSION
    fr = [enc("HEARTBEAT", node, uptime_ms=1000, state=1, counter=1, proto_major=major,
              proto_minor=minor),
          enc("FW_VERSION", node, proto_major=major, proto_minor=minor, fw_major=0, fw_minor=1,
              fw_patch=0),
          enc("STATUS", node, page=0, mode=1, estimator=4, sensor_missing=1, telemetry_divider=1,
              isr_load=12.5, can_down=1),
          enc("STATUS", node, page=2, samples_processed=777),
          enc("STATUS", node, page=9, samples_bad=5),
          enc("STATUS", node, page=11, rx_overruns=6),
          enc("RESET_REPORT", node, page=0, cause=4, count=3, pc=0x08001234),
          enc("RESET_REPORT", node, page=1, cfsr=0x02000000)]
    for i in range(100):
        fr += [enc("ESTIMATE", node, alpha_r=1e-3 + 1e-6 * i, accel=9.8e-3 + 1e-5 * i),
               enc("OSC_STATE", node, alpha_c=3e-4, alpha_s=4e-4),
               enc("ESTIMATE_INFO", node, seq=i, estimator=4, valid=1, innovation=0.0)]
    fr.append((0x7FF, b"\x01"))  # not a plumb frame
    for i, (fid, data) in enumerate(fr):
        msg = can.Message(timestamp=t + 0.001 * i, arbitration_id=fid, data=data, is_extended_id=False)
        lines.append(candump_line(msg, "vcan0"))
    path.write_text("".join(lines))


def test_headless_view_of_a_log(tmp_path, capsys):
    major, minor = VERSION
    log = tmp_path / "run.log"
    write_log(log, node=3)
    assert monitor.main(["--log", str(log), "--headless", "--fast"]) == 0
    out = capsys.readouterr().out
    assert "lsq-q31 / RUN" in out
    assert "alpha_r  0.001099 rad" in out and "acceleration  0.01079 m/s^2" in out
    assert "amplitude 0.0005 rad" in out and "phase 53.1 deg" in out
    assert "sensor missing, can down" in out
    assert "bad 5" in out and "rx_overruns 6" in out
    assert ("last reset  fault, 3 watchdog/fault resets since power-on; pc 0x08001234,\n"
            "                  cfsr 0x02000000 (DIVBYZERO)") in out  # wrapped to 80 columns
    assert "health  sensor missing, can down, reset by fault" in out
    assert "load 12.50 %" in out and "processed 777" in out
    assert "1 not plumb" in out and f"protocol  {major}.{minor} (DBC {major}.{minor})" in out
    assert "acceleration, node 3:" in out


def test_ekf_pages_and_diverged_flag(tmp_path, capsys):
    """STATUS pages 12 and 13 (the running ekf's NIS, step alarms, w,
    divergence resets) and page 0's diverged flag, in words; NaN (no ekf
    running) shows no ekf row."""
    log = tmp_path / "ekf.log"
    fr = [enc("STATUS", 0, page=0, mode=1, estimator=7, diverged=1, telemetry_divider=1),
          enc("STATUS", 0, page=12, ekf_nis=1.25, ekf_steps=3),
          enc("STATUS", 0, page=13, ekf_w_hz=2.0078125, ekf_divergences=1)]
    log.write_text("".join(candump_line(can.Message(timestamp=1700000000.0 + 0.1 * i, arbitration_id=f,
                                                    data=d, is_extended_id=False), "vcan0")
                           for i, (f, d) in enumerate(fr)))
    assert monitor.main(["--log", str(log), "--headless", "--fast"]) == 0
    out = capsys.readouterr().out
    assert "ekf-q31 / RUN" in out
    assert "ekf  w 2.007812 Hz, NIS 1.25, 3 step alarms, 1 divergence resets" in out
    assert "health  diverged" in out
    nan = float("nan")
    log.write_text("".join(candump_line(can.Message(timestamp=1700000000.0 + 0.1 * i, arbitration_id=f,
                                                    data=d, is_extended_id=False), "vcan0")
                           for i, (f, d) in enumerate([
                               enc("STATUS", 0, page=0, mode=1, estimator=1, telemetry_divider=1),
                               enc("STATUS", 0, page=12, ekf_nis=nan),
                               enc("STATUS", 0, page=13, ekf_w_hz=nan)])))
    assert monitor.main(["--log", str(log), "--headless", "--fast"]) == 0
    out = capsys.readouterr().out
    assert "lsq / RUN" in out and "\n ekf" not in out and "NIS" not in out


def test_errors_are_one_line(tmp_path, capsys):
    assert monitor.main(["--log", str(tmp_path / "none.log"), "--headless"]) == 1
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.log"
    bad.write_text("this is not a candump log\n")
    rc = monitor.main(["--log", str(bad), "--headless"])
    err = capsys.readouterr().err
    assert rc in (0, 1) and "Traceback" not in err


def test_tui_keys(tmp_path):
    """The textual app under its pilot: it shows the log's values; p pauses,
    r resets the counters, n moves to the next node, q quits."""
    log = tmp_path / "run.log"
    write_log(log, node=0)
    with open(log, "a") as f:  # a second node
        fid, data = enc("ESTIMATE", 5, alpha_r=2e-3, accel=0.02)
        f.write(candump_line(can.Message(timestamp=1700000001.0, arbitration_id=fid, data=data,
                                         is_extended_id=False), "vcan0"))
    args = monitor.main.__globals__["argparse"].Namespace(
        log=str(log), fast=True, node=0, screenshot=None, screenshot_after=1.0, can=None, slcan=None)
    state = monitor.MonitorState(DB)
    src = monitor.Source(args)

    async def drive():
        from textual.widgets import Static
        app = monitor.make_app(args, state, src)
        async with app.run_test() as pilot:
            await pilot.pause(0.6)
            view = str(app.query_one("#view", Static).render())
            assert "lsq-q31 / RUN" in view and "0.001099" in view
            await pilot.press("p")
            await pilot.pause(0.3)
            assert "paused" in str(app.query_one("#view", Static).render())
            await pilot.press("p", "r")
            await pilot.pause(0.3)
            assert state.unknown == 0
            await pilot.press("n")
            await pilot.pause(0.3)
            assert app.node == 5 and "0.002" in str(app.query_one("#view", Static).render())
            await pilot.press("q")
    try:
        asyncio.run(drive())
    finally:
        src.close()


# ---- health you can trust (issue 12) ----------------------------------------

def log_of(path, frames, t0=1700000000.0):
    """A candump log of (t, (id, data)) pairs."""
    path.write_text("".join(candump_line(can.Message(timestamp=t0 + t, arbitration_id=fid, data=data,
                                                     is_extended_id=False), "vcan0")
                            for t, (fid, data) in frames))


def heartbeat(node=0, state=1, counter=0):
    return enc("HEARTBEAT", node, uptime_ms=1000 * counter, state=state, counter=counter & 0xFF,
               proto_major=VERSION[0], proto_minor=VERSION[1])


def headless(*argv):
    """rc, stdout, stderr of plumb-monitor --headless --fast; stdout's
    wrapped rows joined again (one space for a line break and its indent)."""
    import contextlib
    import io
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = monitor.main([*argv, "--headless", "--fast"])
    return rc, unwrap(out.getvalue()), err.getvalue()


def unwrap(text):
    """A view's continuation lines (indented past the labels) joined to their row."""
    import re
    return re.sub(r"\n {18,}(?=\S)", " ", text)


def test_node_lost_is_an_alarm(tmp_path):
    """Heartbeats stop at 3 s, estimates go on to 8 s: node lost, not
    "health ok / RUN"; with heartbeats to the end, no alarm."""
    def frames(hb_until):
        fr = [(0.0, enc("STATUS", 0, page=0, mode=1, estimator=1, telemetry_divider=1))]
        fr += [(float(i), heartbeat(counter=i)) for i in range(0, hb_until + 1)]
        fr += [(0.1 * i, enc("ESTIMATE", 0, alpha_r=1e-3, accel=1e-2)) for i in range(1, 81)]
        return sorted(fr, key=lambda f: f[0])
    log = tmp_path / "lost.log"
    log_of(log, frames(3))
    rc, out, _ = headless("--log", str(log))
    assert rc == 0
    assert "ALARM  node lost: no HEARTBEAT for 5.0 s (limit 3 periods of 1 s); its last frame 0.0 s ago" in out
    assert "health  node lost" in out and "health  ok" not in out
    assert "lsq / RUN when last heard" in out
    log_of(log, frames(8))
    rc, out, _ = headless("--log", str(log))
    assert rc == 0 and "node lost" not in out and "ALARM" not in out and "health  ok" in out


def test_no_samples_is_an_alarm(tmp_path):
    log = tmp_path / "none.log"
    base = [(0.0, heartbeat()), (0.1, enc("STATUS", 0, page=0, mode=1, estimator=1, telemetry_divider=1))]
    log_of(log, base + [(0.2, enc("STATUS", 0, page=1, samples_received=0))])
    rc, out, _ = headless("--log", str(log))
    assert rc == 0 and "ALARM  no samples: samples_received 0" in out and "health  no samples" in out
    # received, then stuck over a cycle of the STATUS pages
    log_of(log, base + [(0.2, enc("STATUS", 0, page=1, samples_received=1500)),
                        (2.5, enc("STATUS", 0, page=1, samples_received=1500)), (2.6, heartbeat(counter=2))])
    rc, out, _ = headless("--log", str(log))
    assert "ALARM  no samples: samples_received stays at 1500 (STATUS page 1, over 2.3 s)" in out
    log_of(log, base + [(0.2, enc("STATUS", 0, page=1, samples_received=1500)),
                        (2.5, enc("STATUS", 0, page=1, samples_received=3800)), (2.6, heartbeat(counter=2))])
    rc, out, _ = headless("--log", str(log))
    assert "no samples" not in out and "received 3800" in out and "health  ok" in out


def test_fault_reset_and_sensor_fault_in_words(tmp_path):
    log = tmp_path / "fault.log"
    log_of(log, [(0.0, enc("RESET_REPORT", 0, page=0, cause=3, count=2, pc=0x08000400)),
                 (0.01, enc("RESET_REPORT", 0, page=1, cfsr=0x00000082)),
                 (0.1, heartbeat(state=3)),
                 (0.2, enc("STATUS", 0, page=0, mode=3, estimator=1, telemetry_divider=1))])
    rc, out, _ = headless("--log", str(log))
    assert rc == 0
    assert "ALARM  sensor fault: mode FAULT" in out
    assert "health  sensor fault (mode FAULT), reset by watchdog" in out
    assert "last reset  watchdog, 2 watchdog/fault resets since power-on; pc 0x08000400," in out
    assert "cfsr 0x00000082 (DACCVIOL MMARVALID)" in out


def test_ekf_out_of_range_step_diverged_in_words(tmp_path):
    """Protocol 1.6: ESTIMATE_INFO's out_of_range, step and diverged bits in
    words on the estimate row; out of range is an alarm (with STATUS page
    23's ekf_parked: the unstable equilibrium's state left the interval,
    and its range exits on the ekf row); ESTIMATE_INFO's diverged (this
    sample) is not page 0's diverged flag (the health row)."""
    log = tmp_path / "range.log"
    base = [(0.0, heartbeat()),
            (0.1, enc("STATUS", 0, page=0, mode=1, estimator=7, telemetry_divider=1)),
            (0.2, enc("STATUS", 0, page=12, ekf_nis=1.0, ekf_steps=0)),
            (0.3, enc("STATUS", 0, page=13, ekf_w_hz=2.0, ekf_divergences=0))]

    def est(t, **bits):
        return [(t, enc("ESTIMATE", 0, alpha_r=1e-3, accel=1e-2)),
                (t + 0.001, enc("OSC_STATE", 0, alpha_c=0.2, alpha_s=0.0)),
                (t + 0.002, enc("ESTIMATE_INFO", 0, seq=5, estimator=7, innovation=0.0, **bits))]
    log_of(log, base + [(0.4, enc("STATUS", 0, page=23, range_exits=1, ekf_parked=1))]
           + est(0.5, out_of_range=1))
    rc, out, _ = headless("--log", str(log))
    assert rc == 0
    assert ("ALARM  out of range: unstable equilibrium: the state left the linear model's "
            "interval; parked, not valid, until the measurement comes back (1 range exit)") in out
    assert "estimate  seq 5, OUT OF RANGE (unstable equilibrium: state left the linear interval)," in out
    assert "health  OUT OF RANGE" in out
    assert "ekf  w 2 Hz, NIS 1, 0 step alarms, 0 divergence resets, 1 range exits, parked (out of range)" in out
    # not parked (STATUS page 23 says so, or has not come): the bit alone
    log_of(log, base + est(0.5, out_of_range=1))
    rc, out, _ = headless("--log", str(log))
    assert "estimate  seq 5, OUT OF RANGE (|alpha_v| beyond the linear model's interval)," in out
    assert "ALARM  out of range: the state is beyond the linear model's interval (not valid)" in out
    # back in range (a later ESTIMATE_INFO without the bit): no alarm
    log_of(log, base + [(0.4, enc("STATUS", 0, page=23, range_exits=1, ekf_parked=1))]
           + est(0.5, out_of_range=1) + est(0.6, valid=1))
    rc, out, _ = headless("--log", str(log))
    assert "OUT OF RANGE" not in out and "ALARM" not in out and "health  ok" in out
    assert "estimate  seq 5, valid," in out
    # a step restart, a divergence reset: words, no alarm, not page 0's flag
    log_of(log, base + est(0.5, step=1, diverged=1))
    rc, out, _ = headless("--log", str(log))
    assert "estimate  seq 5, step restart, diverged: reset," in out
    assert "ALARM" not in out and "health  ok" in out


def test_node_option_shows_that_node(tmp_path):
    log = tmp_path / "two.log"
    log_of(log, [(0.0, heartbeat(0)), (0.1, enc("ESTIMATE", 0, alpha_r=1e-3, accel=1e-2)),
                 (0.2, heartbeat(3)), (0.3, enc("ESTIMATE", 3, alpha_r=3e-3, accel=3e-2))])
    rc, out, _ = headless("--log", str(log), "--node", "3")
    assert rc == 0
    assert "node  3\n" in out and "node  0" not in out and "alpha_r  0.003 rad" in out
    assert "acceleration, node 3:" in out and "node 0:" not in out
    log_of(log, [(0.0, heartbeat(0)), (0.5, enc("ESTIMATE", 0, alpha_r=1e-3, accel=1e-2))])
    rc, out, _ = headless("--log", str(log), "--node", "3")
    assert rc == 0
    assert "node  3: silent: no frames from node 3 in the log (0.5 s); nodes heard: 0" in out
    assert "alpha_r" not in out


def test_node_option_on_a_bus_and_the_duration(monkeypatch, request):
    """A live bus (python-can's virtual one) where node 0 talks: --node 3
    says node 3 is silent, within --duration-s; the default duration is in
    --help."""
    import threading
    import can.interfaces.virtual
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    ch, stop = request.node.name, threading.Event()

    def talk():
        b = can.Bus(interface="virtual", channel=ch)
        i = 0
        while not stop.is_set():
            if can.interfaces.virtual.channels.get(ch) and len(can.interfaces.virtual.channels[ch]) > 1:
                fid, data = heartbeat(0, counter=i)
                b.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
                i += 1
            stop.wait(0.05)
        b.shutdown()
    t = threading.Thread(target=talk)
    t.start()
    try:
        import contextlib
        import io
        out = io.StringIO()
        t0 = time.monotonic()
        with contextlib.redirect_stdout(out):
            rc = monitor.main(["--can", ch, "--node", "3", "--headless", "--duration-s", "1"])
        took = time.monotonic() - t0
    finally:
        stop.set()
        t.join()
    assert rc == 0 and took < 30
    assert "node  3: silent: no frames from node 3 in 1." in out.getvalue()
    assert "nodes heard: 0" in out.getvalue()
    ap_help = io.StringIO()
    with contextlib.redirect_stdout(ap_help), pytest.raises(SystemExit):
        monitor.main(["--help"])
    assert "--duration-s" in ap_help.getvalue() and f"default {monitor.HEADLESS_BUS_S:g}" in ap_help.getvalue()


def test_nan_is_shown_as_nan(tmp_path):
    nan = float("nan")
    log = tmp_path / "nan.log"
    log_of(log, [(0.0, heartbeat()),
                 (0.1, enc("STATUS", 0, page=0, mode=1, estimator=7, telemetry_divider=1)),
                 (0.2, enc("STATUS", 0, page=12, ekf_nis=nan, ekf_steps=1)),
                 (0.3, enc("ESTIMATE", 0, alpha_r=nan, accel=nan)),
                 (0.4, enc("OSC_STATE", 0, alpha_c=nan, alpha_s=nan)),
                 (0.5, enc("ESTIMATE_INFO", 0, seq=1, estimator=7, valid=0, innovation=nan))])
    rc, out, err = headless("--log", str(log))
    assert rc == 0 and "Traceback" not in err
    assert "alpha_r  nan rad  (not finite)" in out and "acceleration  nan m/s^2  (not finite)" in out
    assert "amplitude nan rad, phase nan deg" in out and "innovation nan rad" in out
    assert "not finite  1 of 1 estimates" in out


def test_headless_into_a_closed_pipe_is_quiet(tmp_path):
    """plumb-monitor --headless | head: the pipe closes early; no BrokenPipe traceback."""
    import subprocess
    import sys
    log = tmp_path / "run.log"
    write_log(log)
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first line
    try:
        p = subprocess.run([sys.executable, "-m", "plumb_tools.monitor", "--log", str(log),
                            "--headless", "--fast"], stdout=w, stderr=subprocess.PIPE, text=True,
                           timeout=120)
    finally:
        os.close(w)
    assert "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr, p.stderr
    assert p.returncode == 0 and p.stderr == ""


def counters_log(path):
    pages = {1: "samples_received", 2: "samples_processed", 3: "samples_missed", 4: "samples_late",
             5: "tx_dropped", 6: "rx_ignored", 7: "bus_errors", 8: "isr_cycles_max", 9: "samples_bad",
             10: "link_dropped", 11: "rx_overruns"}
    fr = [(0.0, heartbeat()), (0.05, enc("STATUS", 0, page=0, mode=1, estimator=1, telemetry_divider=1))]
    for i, (page, name) in enumerate(pages.items()):
        sig = {name: 4000000000 - i}
        if page == 7:
            sig["bus_off_events"] = 16000000
        fr.append((0.1 + 0.1 * i, enc("STATUS", 0, page=page, **sig)))
    log_of(path, fr)


def test_counters_fit_the_width(tmp_path):
    log = tmp_path / "counters.log"
    counters_log(log)
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = monitor.main(["--log", str(log), "--headless", "--fast"])
    assert rc == 0
    lines = buf.getvalue().splitlines()
    assert max(len(x) for x in lines) <= 80, [x for x in lines if len(x) > 80]
    start = next(i for i, x in enumerate(lines) if x.lstrip().startswith("counters  "))
    block = [lines[start]] + [x for x in lines[start + 1:start + 6] if x.startswith(" " * 18)]
    assert len(block) > 1  # wrapped deliberately, continuation under the text
    text = " ".join(x.strip() for x in block)
    assert "received 4000000000, processed 3999999999, missed 3999999998" in text
    assert "bus_off_events 16000000" in text


def test_tui_wraps_to_the_terminal(tmp_path):
    log = tmp_path / "counters.log"
    counters_log(log)
    args = monitor.main.__globals__["argparse"].Namespace(
        log=str(log), fast=True, node=0, screenshot=None, screenshot_after=1.0, can=None, slcan=None)
    state = monitor.MonitorState(DB)
    src = monitor.Source(args)

    async def drive():
        from textual.widgets import Static
        app = monitor.make_app(args, state, src)
        async with app.run_test(size=(64, 50)) as pilot:
            deadline = time.monotonic() + 60
            view = ""
            while "bus_off_events" not in view and time.monotonic() < deadline:
                await pilot.pause(0.05)
                view = str(app.query_one("#view", Static).render())
            assert "bus_off_events 16000000" in view
            assert max(len(x) for x in view.splitlines()) <= 62
            await pilot.press("q")
    try:
        asyncio.run(drive())
    finally:
        src.close()


def test_quit_on_slcan_is_clean(tmp_path, capsys, request):
    """The UI on an SLCAN link, ended (as q does): no CanOperationError, no
    traceback, exit 0 (the reader stops before the port closes)."""
    from test_busio import SlcanLink
    link = SlcanLink(request.node.name)
    try:
        rc = monitor.main(["--slcan", link.url, "--screenshot", str(tmp_path / "s.svg"),
                           "--screenshot-after", "0.5"])
    finally:
        link.close()
    err = capsys.readouterr().err
    assert rc == 0 and err == "", err
    assert (tmp_path / "s.svg").exists()


def test_other_log_formats(tmp_path):
    """--log takes every format python-can reads: the same view from a .blf
    and a python-can .csv as from the candump log."""
    src = tmp_path / "run.log"
    write_log(src, node=0)
    msgs = list(can.LogReader(str(src)))
    views = []
    for ext in (".blf", ".csv", ".asc", ".db"):
        p = tmp_path / f"run{ext}"
        w = can.Logger(str(p))
        for m in msgs:
            w.on_message_received(m)
        w.stop()
        rc, out, err = headless("--log", str(p))
        assert rc == 0, err
        views.append(out)
        assert "lsq-q31 / RUN" in out and "alpha_r  0.001099 rad" in out
    assert len(set(views)) == 1
