# Issue 11, item 5: plumb-monitor on a log with a NaN estimate (the
# firmware sends one when an estimator's state is not finite).
# How it showed: `plumb-monitor --log run.log --headless` printed the view,
# then died in the acceleration sparkline with "ValueError: cannot convert
# float NaN to integer" (exit 1, a traceback); the textual UI died alike in
# textual's Sparkline.
# Fix: a NaN or inf estimate is shown as nan / inf "(not finite)" and
# counted ("not finite: N of M estimates"); the sparklines (the text one and
# textual's) leave it out (a gap); exit 0. The exit codes are in the --help
# epilog.
from __future__ import annotations

import asyncio
import os
import sys
import time

import can
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools", "tests"))
from test_monitor import DB, enc  # noqa: E402

from plumb_tools import monitor  # noqa: E402
from plumb_tools.log import candump_line  # noqa: E402

NAN, INF = float("nan"), float("inf")


def nan_log(path):
    frames = [enc("STATUS", 0, page=0, mode=1, estimator=1, telemetry_divider=1)]
    for i, (ar, acc) in enumerate([(1e-3, 1e-2), (NAN, NAN), (2e-3, 2e-2), (INF, NAN)]):
        frames += [enc("ESTIMATE", 0, alpha_r=ar, accel=acc),
                   enc("OSC_STATE", 0, alpha_c=NAN if i == 1 else 1e-4, alpha_s=1e-4),
                   enc("ESTIMATE_INFO", 0, seq=i, estimator=1, valid=1,
                       innovation=NAN if i == 1 else 0.0)]
    path.write_text("".join(
        candump_line(can.Message(timestamp=1700000000.0 + 0.01 * i, arbitration_id=fid, data=data,
                                 is_extended_id=False), "vcan0")
        for i, (fid, data) in enumerate(frames)))


def test_headless_nan_estimate_is_shown_and_counted(tmp_path, capsys):
    log = tmp_path / "nan.log"
    nan_log(log)
    rc = monitor.main(["--log", str(log), "--headless", "--fast"])
    out = capsys.readouterr()
    assert "Traceback" not in out.err and out.err == ""
    assert rc == 0
    assert "alpha_r  inf rad  (not finite)" in out.out
    assert "acceleration  nan m/s^2  (not finite)" in out.out
    assert "not finite  2 of 4 estimates" in out.out
    spark = [ln for ln in out.out.splitlines() if ln.startswith("acceleration, node 0:")]
    assert spark == ["acceleration, node 0: ▁ █ "]  # the NaN ones are gaps


def test_tui_nan_estimate(tmp_path):
    """The textual UI under its pilot: the log's NaN estimates do not stop it."""
    log = tmp_path / "nan.log"
    nan_log(log)
    args = monitor.main.__globals__["argparse"].Namespace(
        log=str(log), fast=True, node=0, screenshot=None, screenshot_after=1.0, can=None, slcan=None)
    state = monitor.MonitorState(DB)
    src = monitor.Source(args)

    async def drive():
        from textual.widgets import Sparkline, Static
        app = monitor.make_app(args, state, src)
        async with app.run_test() as pilot:
            deadline = time.monotonic() + 60
            view = ""
            while "not finite  2 of 4" not in view and time.monotonic() < deadline:
                await pilot.pause(0.05)
                view = str(app.query_one("#view", Static).render())
            assert "not finite  2 of 4" in view and "nan m/s^2" in view
            assert app.query_one("#spark", Sparkline).data == pytest.approx([1e-2, 2e-2])
            await pilot.pause()  # one more refresh: the sparkline drawn
            await pilot.press("q")
    try:
        asyncio.run(drive())
    finally:
        src.close()


def test_help_documents_exit_codes(capsys):
    try:
        monitor.main(["--help"])
    except SystemExit as e:
        assert e.code == 0
    assert "exit status: 0 done" in capsys.readouterr().out
