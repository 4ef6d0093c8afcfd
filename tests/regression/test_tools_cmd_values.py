# Issue 11, item 5: plumb-cmd and values the COMMAND or RESPONSE frame
# cannot carry, or a node's answer that is no number.
# How it showed: `plumb-cmd set window 1e40` and `ping 1e39` died with
# "OverflowError: float too large to pack with f format" (a traceback, and
# after GET_VERSION had gone out); `ping abc` with a ValueError; a node
# answering NaN (or inf) to GET_VERSION with "ValueError: cannot convert
# float NaN to integer", as did NaN answers to `get estimator`, `train save`
# and `weights load`; a RESPONSE result of 250 gave exit 10 + 250 = 260,
# which the shell sees as 4 ("protocol mismatch").
# Fix: COMMAND and RESPONSE are encoded and decoded by cantools; a value is
# checked against the DBC's range of COMMAND value (cantools' strict encode,
# the range from the signal's minimum/maximum) before the bus is opened:
# exit 2 and the range in one line, nothing sent. A GET_VERSION answer that
# is no version is a protocol mismatch (exit 4, one line); other non-finite
# answers are printed (nan, inf). A refusal with a result the DBC does not
# name exits 9 (10 + result only for named results), so exit codes stay
# within 0..255; all documented in the --help epilog.
from __future__ import annotations

import os
import sys

import can
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools", "tests"))
from test_cmd import FakeNode  # noqa: E402

from plumb_tools import cmd  # noqa: E402
from plumb_tools.busio import load_dbc  # noqa: E402

NAN, INF = float("nan"), float("inf")
VALUE = load_dbc().get_message_by_name("COMMAND").get_signal_by_name("value")
RANGE = f"{VALUE.minimum:g} .. {VALUE.maximum:g}"


def run(capsys, *argv):
    rc = cmd.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_line(err: str) -> bool:
    return "Traceback" not in err and err.count("\n") == 1


@pytest.fixture
def virtual(monkeypatch):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")


@pytest.mark.parametrize("argv", [["set", "window", "1e40"], ["ping", "1e39"],
                                  ["ping", "-1e39"], ["set", "window", "inf"],
                                  ["set", "sigma", "-inf"]])
def test_value_beyond_the_dbc_range_is_refused_before_sending(virtual, capsys, request, argv):
    ch = request.node.name
    node = FakeNode(ch)
    listener = can.Bus(interface="virtual", channel=ch)
    try:
        rc, out, err = run(capsys, "--can", ch, *argv)
        assert rc == 2 and one_line(err) and out == ""
        assert f"{' '.join(argv)}: outside {RANGE}" in err and "nothing sent" in err
        # the virtual bus delivers on send: anything sent would be queued now
        assert listener.recv(0) is None and node.commands == 0
    finally:
        listener.shutdown()
        node.close()


def test_range_edges_and_nan_still_go_to_the_node(virtual, capsys, request):
    node = FakeNode(request.node.name, alive=True)
    try:
        rc, out, _ = run(capsys, "--can", request.node.name, "ping", f"{VALUE.maximum!r}")
        assert rc == 0 and "ping 3.4e+38 -> 3.4e+38" in out
        rc, out, _ = run(capsys, "--can", request.node.name, "ping", "nan")  # the node judges
        assert rc == 0 and "ping nan -> nan" in out
    finally:
        node.close()


def test_not_a_number(virtual, capsys):
    rc, out, err = run(capsys, "--can", "nobody", "ping", "abc")
    assert rc == 2 and one_line(err) and "ping: 'abc' is not a number" in err
    rc, out, err = run(capsys, "--can", "nobody", "set", "window", "5OO")
    assert rc == 2 and one_line(err) and "set window: '5OO' is not a number" in err


@pytest.mark.parametrize("answer", [NAN, INF, -1.0, 70000.0, 259.5])
def test_version_answer_that_is_no_version(virtual, capsys, request, answer):
    node = FakeNode(request.node.name, answers={9: (0, answer)})
    try:
        for verb in (["version"], ["ping"]):
            rc, out, err = run(capsys, "--can", request.node.name, *verb)
            assert rc == 4 and one_line(err) and "answered GET_VERSION with" in err
            assert "not a protocol version" in err
    finally:
        node.close()


@pytest.mark.parametrize("argv,op,shown", [
    (["get", "estimator"], 5, "estimator = nan"),
    (["get", "window"], 5, "window = nan"),
    (["set", "estimator", "lsq"], 6, "estimator = nan"),
    (["train", "save"], 12, "train save: version nan"),
    (["weights", "load"], 13, "weights load: version nan")])
def test_nan_answers_are_printed(virtual, capsys, request, argv, op, shown):
    node = FakeNode(request.node.name, answers={op: (0, NAN)})
    try:
        rc, out, err = run(capsys, "--can", request.node.name, *argv)
        assert rc == 0 and err == "" and shown in out
    finally:
        node.close()


# 10: the first result the DBC does not name (7..9 came with issue 11: LOCKED ...)
@pytest.mark.parametrize("result", [10, 120, 250, 255])
def test_result_the_dbc_does_not_name_exits_within_0_255(virtual, capsys, request, result):
    node = FakeNode(request.node.name, answers={10: (result, 0.0), 5: (result, 0.0)})
    try:
        rc, out, err = run(capsys, "--can", request.node.name, "ping")
        assert 0 <= rc <= 255 and rc == 9  # was 10 + result: 260 for 250, the shell's 4
        assert one_line(err) and f"refused: ping: result {result} (not named in the DBC)" in err
        rc, out, err = run(capsys, "--can", request.node.name, "get", "--all")
        assert rc == 9 and f"estimator: result {result} (not named in the DBC)" in out
    finally:
        node.close()


def test_named_results_keep_10_plus_result(virtual, capsys, request):
    node = FakeNode(request.node.name, answers={10: (3, 0.0)})
    try:
        rc, _, err = run(capsys, "--can", request.node.name, "ping")
        assert rc == 13 and "OUT_OF_RANGE" in err and one_line(err)
    finally:
        node.close()


def test_help_documents_the_exit_codes(capsys):
    with pytest.raises(SystemExit) as e:
        cmd.main(["--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "9 a refusal with a result the DBC does not name" in text
    assert "outside the DBC's range of COMMAND value" in text
    assert "its GET_VERSION answer is no version" in text
