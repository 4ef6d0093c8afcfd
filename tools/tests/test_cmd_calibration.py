"""plumb-cmd's calibration verbs (train ..., weights ...) against a scripted
node on python-can's virtual bus, with tools/plumb.dbc (protocol 1.3: the
opcodes, parameters and STATUS pages of docs/calibration.md); and what they
say against an older DBC without them."""
from __future__ import annotations

import re
import struct
import threading

import can
import cantools
import pytest

from plumb_tools import cmd
from plumb_tools.busio import DBC_PATH, dbc_protocol
from test_weights import VECTOR


def numbers(db) -> dict:
    """{name: number} of the calibration opcodes, parameters and weights states."""
    out = {}
    for msg, sig in (("COMMAND", "opcode"), ("COMMAND", "index"), ("STATUS", "weights_state")):
        out.update({str(v): int(k) for k, v in
                    db.get_message_by_name(msg).get_signal_by_name(sig).choices.items()})
    return out


def older_dbc(path) -> str:
    """tools/plumb.dbc without the calibration additions (as protocol 1.2 had it)."""
    t = open(DBC_PATH).read()
    t = re.sub(r' 1[1-3] "(TRAIN_ABORT|SAVE_WEIGHTS|LOAD_WEIGHTS)"', "", t)
    t = re.sub(r' 1[6-9] "(train_tol|train_hold|retune|step_restart)"', "", t)
    t = re.sub(r'^(SG_ (train|weights)_\w+ m\d+ .*|CM_ SG_ 768 (train|weights)_.*|'
               r'SIG_VALTYPE_ 768 train_.*|VAL_ 768 (weights|train)_state .*)\n', "", t, flags=re.M)
    t = re.sub(r'^ SG_ (train|weights)_\w+ m\d+ .*\n', "", t, flags=re.M)
    t = re.sub(r' 1[4-9] "(train|weights)_\w+"', "", t)
    t = t.replace(' SG_ page M : 0|8@1+ (1,0) [0|19]', ' SG_ page M : 0|8@1+ (1,0) [0|13]')
    t = t.replace('VERSION "plumb protocol 1.3"', 'VERSION "plumb protocol 1.2"')
    path.write_text(t)
    return str(path)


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
                out = float(self.wversion)
        elif op == self.n["LOAD_WEIGHTS"]:
            self.wstate, out = 1, float(self.wversion)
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
                    "train_state": {2: 1}.get(self.mode, 2 if self.trained else 3),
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
                 "trained": self.trained, "no_target": 0, "rejected": 0, "sensor_fault": 0,
                 "out_of_range": 0, "step": 0, "diverged": 0, "innovation": 0.0}), is_extended_id=False))

    def close(self):
        self.stop.set()
        self.join()
        self.bus.shutdown()


@pytest.fixture
def calib(monkeypatch, request):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    db = cantools.database.load_file(DBC_PATH)
    node = TrainingNode(request.node.name, db, numbers(db),
                        rule_met="untrained" not in request.node.name)
    yield request.node.name, DBC_PATH, node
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
    assert rc == 0 and "trained from version 4 (crc 0x1234ABCD), not saved" in out, out
    rc, out = run(capsys, *base, "train", "save")
    assert rc == 0 and "ok: train save: version 5" in out
    rc, out = run(capsys, *base, "weights", "info")
    assert rc == 0 and "version 5, crc 0xCAFEF00D (saved)" in out, out
    rc, out = run(capsys, *base, "train", "start", "bus")
    assert rc == 0 and node.teacher == 0
    rc, out = run(capsys, *base, "train", "abort")
    assert rc == 0 and "ok: train abort" in out and node.mode == 1
    rc, out = run(capsys, *base, "weights", "load")
    assert rc == 0 and "ok: weights load: version 5" in out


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


def test_the_real_dbc_has_the_calibration_numbers():
    """The numbers docs/calibration.md and the firmware (node.h) use."""
    n = numbers(cantools.database.load_file(DBC_PATH))
    assert (n["TRAIN_ABORT"], n["SAVE_WEIGHTS"], n["LOAD_WEIGHTS"]) == (11, 12, 13)
    assert [n[k] for k in ("train_tol", "train_hold", "retune", "step_restart")] == [16, 17, 18, 19]
    assert [n[k] for k in ("none", "loaded", "trained", "saved", "mismatch", "corrupt")] == \
        list(range(6))


def test_an_older_dbc_names_what_is_missing(monkeypatch, request, capsys, tmp_path):
    """Against a DBC without the calibration additions (protocol 1.2): the
    verbs say which opcode or STATUS signal is missing (usage, nothing sent
    but GET_VERSION)."""
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    dbc = older_dbc(tmp_path / "plumb-1.2.dbc")
    db = cantools.database.load_file(dbc)
    assert "TRAIN_ABORT" not in {str(v) for v in db.get_message_by_name("COMMAND")
                                 .get_signal_by_name("opcode").choices.values()}
    assert "train_updates" not in {s.name for s in db.get_message_by_name("STATUS").signals}
    nums = numbers(cantools.database.load_file(DBC_PATH))
    node = TrainingNode(request.node.name, db, nums)  # answers GET_VERSION with 1.2
    try:
        rc, out = run(capsys, "--can", request.node.name, "--dbc", dbc, "train", "abort")
        assert rc == 2 and "no opcode TRAIN_ABORT" in out and "docs/calibration.md" in out
        rc, out = run(capsys, "--can", request.node.name, "--dbc", dbc, "train", "status")
        assert rc == 2 and "STATUS has no train_updates" in out
        rc, out = run(capsys, "--can", request.node.name, "--dbc", dbc, "train",
                      "start")  # opcode 3 exists
        assert rc == 0 and node.teacher == 1
    finally:
        node.close()
