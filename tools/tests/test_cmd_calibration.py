"""plumb-cmd's calibration verbs (train ..., weights ...) against a scripted
node on python-can's virtual bus, with the DBC additions the workflow asks
for (calib_dbc.py: applied to a copy of tools/plumb.dbc); and what they say
with the DBC as it is (the hooks not there yet)."""
from __future__ import annotations

import struct
import threading

import can
import cantools
import pytest

from calib_dbc import draft
from plumb_tools import cmd
from plumb_tools.busio import DBC_PATH, dbc_protocol
from test_weights import VECTOR


class TrainingNode(threading.Thread):
    """A node that trains: TRAIN_START -> mode TRAINING, steps and samples
    within tolerance grow with every STATUS page, the errors shrink; after
    `hold` samples within tolerance the rule is met (trained, mode RUN,
    weights 'trained, not saved'); SAVE_WEIGHTS -> 'saved', version + 1."""

    def __init__(self, channel, db, nums, rule_met=True):
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.db, self.n, self.rule_met = db, nums, rule_met
        self.status = db.get_message_by_name("STATUS")
        self.info = db.get_message_by_name("ESTIMATE_INFO")
        self.pages = sorted(self.status.get_signal_by_name("page").choices)
        self.mode, self.updates, self.within, self.trained = 1, 0, 0, 0
        self.wstate, self.wversion, self.wcrc = 1, 4, 0x1234ABCD
        self.tol, self.hold = 5.77e-6, 40
        self.teacher = None
        self.stop = threading.Event()
        self.start()

    def answer(self, m):
        seq, op, idx = m.data[0], m.data[1], m.data[2]
        value = struct.unpack("<f", bytes(m.data[4:8]))[0]
        res, out = 0, 0.0
        maj, mnr = dbc_protocol(self.db)
        if op == 9:
            out = maj * 256 + mnr
        elif op == 3:
            self.mode, self.within, self.trained, self.teacher = 2, 0, 0, int(value)
        elif op == 4:
            self.mode = 1
        elif op == self.n["TRAIN_ABORT"]:
            self.mode, self.trained, self.wstate = 1, 0, 1
        elif op == self.n["SAVE_WEIGHTS"]:
            if self.mode == 2:
                res = 5
            else:
                self.wstate, self.wversion, self.wcrc = 3, self.wversion + 1, 0xCAFEF00D
        elif op == self.n["LOAD_WEIGHTS"]:
            self.wstate = 1
        elif op == 5:
            out = {self.n["train_tol"]: self.tol, self.n["train_hold"]: float(self.hold)}.get(idx, 0.0)
        self.bus.send(can.Message(arbitration_id=0x090, data=bytes([seq, op, res, idx]) +
                                  struct.pack("<f", out), is_extended_id=False))

    def page(self, p):
        sig = {"page": p}
        for s in self.status.signals:
            if s.multiplexer_ids and p in s.multiplexer_ids:
                sig[s.name] = 0
        sig.update({"mode": self.mode, "train_updates": self.updates, "train_within": self.within,
                    "train_err_r": 2e-6, "train_err_c": 3e-6, "train_err_s": 1e-6,
                    "weights_version": self.wversion, "weights_state": self.wstate,
                    "weights_crc": self.wcrc})
        sig = {k: v for k, v in sig.items() if k == "page" or k in {
            s.name for s in self.status.signals if s.multiplexer_ids and p in s.multiplexer_ids}}
        return self.status.encode(sig, strict=False)

    def run(self):
        i = 0
        while not self.stop.is_set():
            m = self.bus.recv(0.005)
            if m is not None and m.arbitration_id == 0x080:
                self.answer(m)
                continue
            p = self.pages[i % len(self.pages)]
            i += 1
            if self.mode == 2 and p == self.pages[0]:  # once per cycle of pages
                self.updates += 50
                self.within += 5 if self.rule_met else 0
                if self.within >= self.hold:
                    self.mode, self.trained, self.wstate = 1, 1, 2
            self.bus.send(can.Message(arbitration_id=0x300, data=self.page(p), is_extended_id=False))
            self.bus.send(can.Message(arbitration_id=0x220, data=self.info.encode(
                {"seq": i & 0xFFFF, "estimator": 2, "valid": 1, "training": int(self.mode == 2),
                 "trained": self.trained, "no_target": 0, "innovation": 0.0}), is_extended_id=False))

    def close(self):
        self.stop.set()
        self.join()
        self.bus.shutdown()


@pytest.fixture
def calib(monkeypatch, request, tmp_path):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    text, nums = draft()
    path = tmp_path / "plumb-calibration.dbc"
    path.write_text(text)
    node = TrainingNode(request.node.name, cantools.database.load_file(str(path)), nums,
                        rule_met="untrained" not in request.node.name)
    yield request.node.name, str(path), node
    node.close()


def run(capsys, *argv):
    rc = cmd.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out + out.err


def test_train_start_status_wait_save_info(calib, capsys):
    ch, dbc, node = calib
    base = ["--can", ch, "--dbc", dbc, "--status-time", "0.4"]
    rc, out = run(capsys, *base, "train", "start")
    assert rc == 0 and "ok: train start (teacher ekf)" in out and node.teacher == 1
    rc, out = run(capsys, *base, "train", "status")
    assert rc == 0 and "mode TRAINING" in out and "steps" in out, out
    assert "samples within tolerance" in out and "/40" in out
    assert "|error| alpha_r 2e-06, alpha_c 3e-06, alpha_s 1e-06 rad" in out
    assert "stops at <= 5.77e-06 for 40 samples" in out
    rc, out = run(capsys, *base, "train", "save")  # refused while training
    assert rc == 15 and "refused: train save: REJECTED" in out
    rc, out = run(capsys, *base, "train", "status", "--wait", "30")
    assert rc == 0 and "training ended" in out and "trained" in out, out
    rc, out = run(capsys, *base, "weights", "info")
    assert rc == 0 and "version 4, crc 0x1234ABCD (trained, not saved)" in out, out
    rc, out = run(capsys, *base, "train", "save")
    assert rc == 0 and "ok: train save" in out
    rc, out = run(capsys, *base, "weights", "info")
    assert rc == 0 and "version 5, crc 0xCAFEF00D (saved)" in out, out
    rc, out = run(capsys, *base, "train", "start", "bus")
    assert rc == 0 and node.teacher == 0
    rc, out = run(capsys, *base, "train", "abort")
    assert rc == 0 and "ok: train abort" in out and node.mode == 1
    rc, out = run(capsys, *base, "weights", "load")
    assert rc == 0 and "ok: weights load" in out


def test_wait_untrained_and_timeout(calib, capsys):
    ch, dbc, node = calib  # this node's training never meets the rule
    base = ["--can", ch, "--dbc", dbc, "--status-time", "0.3"]
    assert run(capsys, *base, "train", "start")[0] == 0
    rc, out = run(capsys, *base, "train", "status", "--wait", "1")
    assert rc == cmd.EXIT_STILL_TRAINING and "still training after 1 s" in out
    assert run(capsys, *base, "train", "stop")[0] == 0
    rc, out = run(capsys, *base, "train", "status", "--wait", "5")
    assert rc == cmd.EXIT_NOT_TRAINED and "stopped before the stopping rule" in out


def test_usage_errors(capsys):
    for args, words in ((["train"], "wrong number"), (["train", "fly"], "unknown train verb"),
                        (["train", "start", "kf"], "teachers: bus, ekf"),
                        (["train", "status", "--wait"], "--wait SECONDS"),
                        (["weights", "dump"], "unknown weights verb")):
        rc, out = run(capsys, "--can", "nowhere0", *args)
        assert rc == 2 and words in out, (args, out)


def test_weights_info_of_a_file(tmp_path, capsys):
    rc, out = run(capsys, "--can", "unused0", "weights", "info", VECTOR)
    assert rc == 0 and "adaline, K = 8, version 3, crc 0x7E153696, trained" in out
    bad = tmp_path / "w.bin"
    bad.write_bytes(open(VECTOR, "rb").read()[:100])
    rc, out = run(capsys, "--can", "unused0", "weights", "info", str(bad))
    assert rc == 2 and "refused" in out and "wrong size" in out
    rc, out = run(capsys, "--can", "unused0", "weights", "info", str(tmp_path / "none"))
    assert rc == 2 and "No such file" in out


def test_the_dbc_as_it_is_names_the_missing_hook(monkeypatch, request, capsys):
    """Against tools/plumb.dbc without the additions: the verbs say which
    opcode or STATUS signal is missing (usage, nothing sent but GET_VERSION)."""
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    db = cantools.database.load_file(DBC_PATH)
    ops = db.get_message_by_name("COMMAND").get_signal_by_name("opcode").choices.values()
    if "TRAIN_ABORT" in {str(v) for v in ops}:
        pytest.skip("the DBC has the calibration hooks now")
    text, nums = draft()
    node = TrainingNode(request.node.name, db, nums)  # answers GET_VERSION with the DBC's version
    try:
        rc, out = run(capsys, "--can", request.node.name, "train", "abort")
        assert rc == 2 and "no opcode TRAIN_ABORT" in out and "docs/calibration.md" in out
        rc, out = run(capsys, "--can", request.node.name, "train", "status")
        assert rc == 2 and "STATUS has no train_updates" in out
        rc, out = run(capsys, "--can", request.node.name, "train", "start")  # opcode 3 exists
        assert rc == 0 and node.teacher == 1
    finally:
        node.close()
