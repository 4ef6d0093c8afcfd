"""plumb-replay's training targets: all three components or alpha_r alone
(the calibration stand's reference, docs/calibration.md), from the truth
column or a constant, each sent just before the SENSOR_SAMPLE with the same
sequence number, encoded as the DBC's TRAINING_TARGET."""
from __future__ import annotations

import numpy as np
import pytest

from plumb_tools import replay
from plumb_tools.busio import load_dbc
from plumb_tools.recording import Recording, write_recording


def rec(n=50, truth=True):
    t = np.arange(n) * 1e-3
    tr = np.column_stack([2e-3 + 1e-6 * np.arange(n), 1e-4 * np.ones(n), -5e-5 * np.ones(n)])
    return Recording(t, tr[:, 0] + tr[:, 1] * np.cos(60 * t), tr if truth else None)


def decoded(it):
    db = load_dbc()
    out = []
    for t, fid, data in it:
        m = db.get_message_by_frame_id(fid)
        out.append((t, m.name, m.decode(data, decode_choices=False)))
    return out


@pytest.mark.parametrize("mode,reference", [("alpha_r", None), ("alpha_r", 0.0021), ("all", None)])
def test_targets_in_step_with_samples(mode, reference):
    r = rec()
    got = decoded(replay.frames(r, 0, 1e-8, mode, 1, reference))
    comps = (0,) if mode == "alpha_r" else (0, 1, 2)
    per = len(comps) + 1
    assert len(got) == per * len(r.t)
    for i in range(len(r.t)):
        block = got[per * i:per * (i + 1)]
        assert block[-1][1] == "SENSOR_SAMPLE" and block[-1][2]["seq"] == i
        for (t, name, sig), c in zip(block[:-1], comps):
            assert name == "TRAINING_TARGET" and sig["seq"] == i and sig["component"] == c
            assert t == block[-1][0]  # sent at the sample's time, before it
            want = reference if reference is not None else r.truth[i, c]
            assert sig["value"] == pytest.approx(want, rel=1e-7)


def test_old_flag_and_refusals():
    r = rec(5)
    assert len(list(replay.frames(r, 0, 1e-8, True, 1))) == 20  # --targets as before: all three
    assert len(list(replay.frames(r, 0, 1e-8, None, 1))) == 5
    with pytest.raises(ValueError):
        list(replay.frames(r, 0, 1e-8, "all", 1, 0.002))


def test_cli(tmp_path, capsys):
    p = tmp_path / "r.csv"
    write_recording(str(p), rec(10))
    log = tmp_path / "o.log"
    assert replay.main([str(p), "--to-candump", str(log), "--targets", "alpha_r"]) == 0
    lines = log.read_text().splitlines()
    assert len(lines) == 20 and lines[0].split()[2].startswith("0C0#00000000")
    assert replay.main([str(p), "--to-candump", str(log), "--reference-rad", "0.002"]) == 0
    assert len(log.read_text().splitlines()) == 20
    assert replay.main([str(p), "--to-candump", str(log), "--targets"]) == 0
    assert len(log.read_text().splitlines()) == 40
    q = tmp_path / "notruth.csv"
    write_recording(str(q), rec(10, truth=False))
    assert replay.main([str(q), "--to-candump", str(log), "--targets", "alpha_r"]) == 2
    assert "needs the true_alpha_r" in capsys.readouterr().err
    assert replay.main([str(q), "--to-candump", str(log), "--reference-rad", "0.002"]) == 0
    with pytest.raises(SystemExit):
        replay.main([str(p), "--to-candump", str(log), "--targets", "all", "--reference-rad", "1"])
