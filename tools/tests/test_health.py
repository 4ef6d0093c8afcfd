"""health.py's alarms from decoded frames (pure: frames and now in, words
out), and plumb-cmd ping reporting them against a fake node on python-can's
virtual bus (test_cmd.FakeNode answers; a telemetry thread beside it sends
what a node sends by itself: HEARTBEAT, STATUS page 1, ESTIMATE)."""
from __future__ import annotations

import threading

import can
import pytest
from test_cmd import FakeNode

from plumb_tools import cmd, health
from plumb_tools.busio import Decoded, load_dbc

DB = load_dbc()
NAN = float("nan")


def D(name, t, **sig):
    return Decoded(name, sig, t)


def kinds(alarms):
    return [a.kind for a in alarms]


def test_heartbeats_that_stop_are_node_lost():
    frames = [D("HEARTBEAT", float(t), state=1) for t in range(4)]
    assert health.alarms(frames, now=4.0) == []
    assert health.alarms(frames, now=5.9) == []
    al = health.alarms(frames + [D("ESTIMATE", 6.5, alpha_r=0.0, accel=0.0)], now=6.5)
    assert kinds(al) == ["node_lost"]
    assert str(al[0]) == ("node lost: no HEARTBEAT for 3.5 s (limit 3 periods of 1 s); its last "
                          "frame 0.0 s ago")
    assert health.HEARTBEAT_PERIOD_S == 1.0  # firmware/src/node.c HEARTBEAT_PERIOD_MS 1000u


def test_never_a_heartbeat():
    assert health.alarms([], now=10.0) == []  # nothing heard, no start given: nothing to judge
    al = health.alarms([], now=10.0, since=6.0)
    assert kinds(al) == ["node_lost"] and "no HEARTBEAT in 4.0 s" in str(al[0])
    assert health.alarms([], now=10.0, since=8.0) == []
    est = [D("ESTIMATE", 0.1 * i, alpha_r=0.0, accel=0.0) for i in range(50)]
    assert kinds(health.alarms(est, now=4.9)) == ["node_lost"]  # counted from its first frame


def test_no_samples():
    hb = [D("HEARTBEAT", 0.0, state=1)]
    assert kinds(health.alarms(hb + [D("STATUS", 0.1, page=1, samples_received=0)], now=0.2)) == \
        ["no_samples"]
    stuck = hb + [D("STATUS", 0.1, page=1, samples_received=7), D("HEARTBEAT", 1.0, state=1),
                  D("HEARTBEAT", 2.0, state=1), D("STATUS", 2.4, page=1, samples_received=7)]
    al = health.alarms(stuck, now=2.5)
    assert kinds(al) == ["no_samples"] and "stays at 7" in str(al[0]) and "2.3 s" in str(al[0])
    growing = stuck[:-1] + [D("STATUS", 2.4, page=1, samples_received=2307)]
    assert health.alarms(growing, now=2.5) == []
    assert health.alarms(hb + [D("STATUS", 0.1, page=1, samples_received=5)], now=0.2) == []


def test_fault_mode_and_fault_reset_in_words():
    frames = [D("RESET_REPORT", 0.0, page=0, cause=4, count=3, pc=0x08001234),
              D("RESET_REPORT", 0.01, page=1, cfsr=0x02000000),
              D("HEARTBEAT", 0.1, state=3)]
    al = health.alarms(frames, now=0.2)
    assert kinds(al) == ["sensor_fault", "fault_reset"]
    assert str(al[1]) == ("reset by fault, 3 watchdog/fault resets since power-on; pc 0x08001234, "
                          "cfsr 0x02000000 (DIVBYZERO)")
    ok = [D("RESET_REPORT", 0.0, page=0, cause=0, count=0, pc=0), D("HEARTBEAT", 0.1, state=1)]
    assert health.alarms(ok, now=0.2) == []


def test_out_of_range_is_an_alarm():
    """Protocol 1.6: the last ESTIMATE_INFO's out_of_range (or STATUS page
    23's ekf_parked, when it came later) is an alarm while it lasts; step
    and diverged are not; a 1.5 node's ESTIMATE_INFO (no such bit) is none."""
    hb = [D("HEARTBEAT", 0.0, state=1)]
    out = hb + [D("ESTIMATE_INFO", 0.1, seq=1, valid=0, out_of_range=1, step=0, diverged=0)]
    al = health.alarms(out, now=0.2)
    assert kinds(al) == ["out_of_range"]
    assert str(al[0]) == "out of range: the state is beyond the linear model's interval (not valid)"
    parked = out + [D("STATUS", 0.15, page=23, range_exits=2, ekf_parked=1)]
    assert str(health.alarms(parked, now=0.2)[0]) == (
        "out of range: unstable equilibrium: the state left the linear model's interval; "
        "parked, not valid, until the measurement comes back (2 range exits)")
    back = parked + [D("ESTIMATE_INFO", 0.3, seq=2, valid=1, out_of_range=0, step=0, diverged=0)]
    assert health.alarms(back, now=0.4) == []  # the newer one: in range again
    # no telemetry (a large divider): page 23 alone says it
    assert kinds(health.alarms(hb + [D("STATUS", 0.1, page=23, range_exits=1, ekf_parked=1)],
                               now=0.2)) == ["out_of_range"]
    assert health.alarms(hb + [D("STATUS", 0.1, page=23, range_exits=1, ekf_parked=0)], now=0.2) == []
    assert health.alarms(hb + [D("ESTIMATE_INFO", 0.1, seq=1, valid=0, out_of_range=0, step=1,
                                 diverged=1)], now=0.2) == []
    assert health.alarms(hb + [D("ESTIMATE_INFO", 0.1, seq=1, valid=0)], now=0.2) == []  # 1.5


def test_nan_never_crashes():
    frames = [D("HEARTBEAT", 0.0, state=NAN), D("STATUS", 0.1, page=1, samples_received=NAN),
              D("STATUS", 0.2, page=0, mode=NAN), D("RESET_REPORT", 0.3, page=0, cause=NAN, count=NAN, pc=NAN),
              D("ESTIMATE", 0.4, alpha_r=NAN, accel=NAN)]
    assert health.alarms(frames, now=0.5) == []
    assert health.reset_words({"cause": NAN}) == "cause ?"


# ---- plumb-cmd ping -----------------------------------------------------------

class Telemetry(threading.Thread):
    """What a node sends by itself, every 50 ms: HEARTBEAT (unless
    heartbeat=False), STATUS page 1 with samples_received (growing, or
    `received` fixed), ESTIMATE and its ESTIMATE_INFO (unless received ==
    0; out_of_range as given)."""

    def __init__(self, channel, node=0, heartbeat=True, received=None, real_cadence=False,
                 out_of_range=0):
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.node, self.heartbeat, self.received = node, heartbeat, received
        self.out_of_range = out_of_range
        # the firmware's: HEARTBEAT every 1 s, STATUS page 1 once per 24 pages (2.4 s)
        self.real = real_cadence
        self.stop = threading.Event()
        self.start()

    def send(self, name, **sig):
        m = DB.get_message_by_name(name)
        full = {s.name: 0 for s in m.signals
                if name != "STATUS" or s.multiplexer_ids in (None, [sig.get("page", 0)])}
        full.update(sig)
        self.bus.send(can.Message(arbitration_id=m.frame_id + self.node, data=m.encode(full, strict=False),
                                  is_extended_id=False))

    def run(self):
        n = 0
        while not self.stop.wait(0.05):
            n += 1
            if self.heartbeat and (not self.real or n % 20 == 1):
                self.send("HEARTBEAT", uptime_ms=50 * n, state=1, counter=n & 0xFF)
            received = self.received if self.received is not None else 1000 + 50 * n
            if not self.real or n % 48 == 40:  # page 1 late in the cycle: after 2 s
                self.send("STATUS", page=1, samples_received=received)
            if received:
                self.send("ESTIMATE", alpha_r=1e-3, accel=1e-2)
                self.send("OSC_STATE", alpha_c=0.0, alpha_s=0.0)
                self.send("ESTIMATE_INFO", seq=n & 0xFFFF, estimator=7, valid=int(not self.out_of_range),
                          out_of_range=self.out_of_range)

    def close(self):
        self.stop.set()
        self.join()
        self.bus.shutdown()


@pytest.fixture
def channel(monkeypatch, request):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    return request.node.name


def ping(capsys, ch, **telemetry):
    """plumb-cmd ping against a FakeNode and a Telemetry(ch, **telemetry)."""
    node, tel = FakeNode(ch), Telemetry(ch, **telemetry)
    try:
        rc = cmd.main(["--can", ch, "ping", "5"])
    finally:
        tel.close()
        node.close()
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_ping_of_a_healthy_node_is_ok(channel, capsys):
    rc, out, err = ping(capsys, channel)
    assert rc == 0 and out == "node 0: ok: ping 5 -> 5\n" and err == ""


def test_ping_without_heartbeat_is_node_lost(channel, capsys):
    """The node answers, but no HEARTBEAT comes within 1.5 periods: alarm, exit 7."""
    rc, out, err = ping(capsys, channel, heartbeat=False)
    assert out == "node 0: ok: ping 5 -> 5\n"
    assert rc == cmd.EXIT_ALARM == 7
    assert "node 0: alarm: node lost: no HEARTBEAT in 1.5 s (one is due every 1 s)" in err
    assert "no samples" not in err and "Traceback" not in err


def test_ping_without_samples(channel, capsys):
    rc, out, err = ping(capsys, channel, received=0)
    assert rc == cmd.EXIT_ALARM
    assert err == "node 0: alarm: no samples: samples_received 0 (STATUS page 1: none since the node started)\n"


def test_ping_reports_an_estimate_out_of_range(channel, capsys):
    """Protocol 1.6: the ekf's ESTIMATE_INFO says out_of_range: alarm, exit 7."""
    rc, out, err = ping(capsys, channel, out_of_range=1)
    assert out == "node 0: ok: ping 5 -> 5\n"
    assert rc == cmd.EXIT_ALARM
    assert err == ("node 0: alarm: out of range: the state is beyond the linear model's "
                   "interval (not valid)\n")


def test_ping_waits_for_page_1_at_the_firmwares_cadence(channel, capsys):
    """Review: STATUS page 1 comes once per 2.4 s; ping heard the heartbeat
    and waits for it (beyond the 1.5 s of the heartbeat check)."""
    rc, out, err = ping(capsys, channel, received=0, real_cadence=True)
    assert rc == cmd.EXIT_ALARM and "no samples: samples_received 0" in err, err


def test_ping_alarm_exit_is_documented(capsys):
    with pytest.raises(SystemExit):
        cmd.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "7 ping answered but with an alarm (node lost, no samples" in text
    assert "sensor fault, out of range, a reset" in text
