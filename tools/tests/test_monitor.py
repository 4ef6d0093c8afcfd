"""plumb-monitor's view from a candump log of plumb traffic (headless), the
textual UI driven by its pilot (keys), and unknown frames counted."""
from __future__ import annotations

import asyncio

import can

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
    assert ("last reset  fault, 3 watchdog/fault resets since power-on; pc 0x08001234, "
            "cfsr 0x02000000 (DIVBYZERO)") in out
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
