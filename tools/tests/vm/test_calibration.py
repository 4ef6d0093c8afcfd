"""The calibration workflow of docs/calibration.md on a real bus (vcan),
end to end, with the commands a user types: replay a training recording of
one instrument with its reference (`plumb-replay --targets alpha_r`), train
the simulator's ADALINE with the ekf as teacher for alpha_c, alpha_s
(`plumb-cmd train start ekf`), wait for the stopping rule (`train status
--wait`), save (`train save`), restart the simulator with the same
`--weights` file, and show that the weights it loads at start give the
trained accuracy on a held-out recording of the same instrument (another
alpha_r, phase and noise), replayed without targets.

The instrument's natural frequency is 2 % above the nominal 2 Hz the
simulator is configured with: the least-squares start leaks the oscillation
into alpha_r (about 1.4e-5 rad RMS at K = 500), the trained weights do not.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from plumb_tools import gen, weights
from plumb_tools.cmd import SIM_KEY, format_key
from plumb_tools.hostsim import run_offline
from plumb_tools.recording import read_estimates, read_recording

sys.path.insert(0, os.path.dirname(__file__))
from test_bus import (BIN, HOSTSIM, IFACE, LSB, WAIT_S, Capture, end_leftovers,  # noqa: E402
                      f32, start_sim, stop_sim)

assert end_leftovers  # autouse here too
pytestmark = pytest.mark.skipif(
    not IFACE or not os.path.exists(f"/sys/class/net/{IFACE or 'none'}"),
    reason="needs PLUMB_CAN_IFACE (a vcan interface that is up); see tests/vm/run.sh")
SIM = ["--lockstep", "--estimator", "adaline", "--omega-hz", "2", "--sigma", "1e-5",
       "--window", "500", "--lsb-rad", str(LSB), "--rate-hz", "1000"]
# one instrument (w 2 % above the nominal 2 Hz): a training run on the stand
# and a held-out run (another alpha_r, phase and noise)
TRAIN = ["w-offset", "--duration-s", "8", "--seed", "1", "--alpha-r", "1e-3"]
HELD = ["w-offset", "--duration-s", "4", "--seed", "2", "--alpha-r", "2.5e-3",
        "--phase-deg", "120"]
TEACHER = "ekf"  # TRAIN_START mode 1: the stand sends alpha_r only


def tool(name, *args, timeout=1200):
    return subprocess.run([os.path.join(BIN, name), *args], capture_output=True, text=True,
                          timeout=timeout)


def cmd(*args):
    # --key: the simulator's default key (issue 11: train start / save need it)
    r = tool("plumb-cmd", "--can", IFACE, "--timeout", "60", "--key", format_key(SIM_KEY), *args)
    print(f"$ plumb-cmd {' '.join(args)}\n{r.stdout}{r.stderr}", end="")
    return r.returncode, r.stdout + r.stderr


def replay(rec, *extra):
    r = tool("plumb-replay", str(rec), "--can", IFACE, "--lsb-rad", str(LSB), "--wait-ack",
             "--ack-timeout", "60", "--no-progress", *extra)
    assert r.returncode == 0, r.stderr


def estimates(frames):
    """alpha_r, valid and trained per sample, from ESTIMATE + ESTIMATE_INFO."""
    est = [f32(m.data[0:4]) for m in frames if m.arbitration_id == 0x200]
    info = [m.data for m in frames if m.arbitration_id == 0x220]
    n = min(len(est), len(info))
    valid = np.array([(d[2] >> 4) & 1 for d in info[:n]], bool)
    trained = np.array([(d[2] >> 6) & 1 for d in info[:n]], bool)
    return np.array(est[:n]), valid, trained


def rms(a, truth, valid, sl=slice(None)):
    a, t, v = a[sl], truth[sl], valid[sl]
    return float(np.sqrt(np.mean((a[v] - t[v]) ** 2)))


def test_train_save_restart_load_accuracy(tmp_path):
    tr, held = tmp_path / "train.csv", tmp_path / "held.csv"
    assert gen.main([TRAIN[0], "-o", str(tr), *TRAIN[1:]]) == 0
    assert gen.main([HELD[0], "-o", str(held), *HELD[1:]]) == 0
    rec_t, rec_h = read_recording(str(tr)), read_recording(str(held))
    # the untrained network on the held-out run (the least-squares start), offline
    off = tmp_path / "untrained.csv"
    run_offline(HOSTSIM, str(held), str(off), "adaline", 2.0, 1e-5, window=500, lsb_rad=LSB,
                rate_hz=1000)
    o = read_estimates(str(off))
    untrained = rms(o["alpha_r"], rec_h.truth[:, 0], o["valid"] > 0)
    wfile = tmp_path / "weights.bin"
    sim_args = SIM + ["--weights", str(wfile)]

    # ---- train on the stand: the reference alpha_r, the ekf as teacher ------
    cap = Capture([{"can_id": 0x200, "can_mask": 0x7C0}])
    sim = start_sim(*sim_args)
    rc, out = cmd("weights", "info")
    assert rc == 0 and "weights: none" in out, out
    rc, out = cmd("train", "start", TEACHER)
    assert rc == 0 and f"ok: train start (teacher {TEACHER})" in out, out
    replay(tr, "--targets", "alpha_r" if TEACHER == "ekf" else "all")
    n = len(rec_t.t)
    cap.wait(lambda fr: sum(m.arbitration_id == 0x220 for m in fr) >= n,
             f"the telemetry of all {n} training samples", timeout=2 * WAIT_S)
    a, valid, trained = estimates(cap.stop())
    assert trained.any(), "the stopping rule was never met"
    k = int(np.argmax(trained))
    tail = rms(a, rec_t.truth[:, 0], valid, slice(k, None))
    head = rms(a, rec_t.truth[:, 0], valid, slice(0, 1000))
    print(f"training: rule met at sample {k}, alpha_r RMS {head:.3g} rad (first valid "
          f"second) -> {tail:.3g} rad (after the rule); untrained on the held-out run "
          f"{untrained:.3g} rad")
    assert tail < 0.3 * untrained

    # ---- the rule met; save; what the node and the file say -----------------
    rc, out = cmd("train", "status", "--wait", "600")
    assert rc == 0 and "training ended" in out and "training rule" in out, out
    rc, out = cmd("train", "save")
    assert rc == 0 and "ok: train save: version 1" in out, out
    rc, info = cmd("weights", "info")
    assert rc == 0 and "(saved)" in info, info
    img = weights.read(str(wfile))  # the simulator's file, atomically written
    assert img.trained and img.variant == "adaline" and img.window == 500 and img.version == 1
    assert f"crc 0x{img.crc:08X}" in info and "version 1," in info
    rc, out = cmd("weights", "info", str(wfile))
    assert rc == 0 and f"crc 0x{img.crc:08X}, trained" in out, out
    stop_sim(sim)

    # ---- restart with the same file: loaded at start; the held-out run ------
    cap = Capture([{"can_id": 0x200, "can_mask": 0x7C0}])
    sim = start_sim(*sim_args)
    rc, info2 = cmd("weights", "info")
    assert rc == 0 and "loaded from storage" in info2 and f"crc 0x{img.crc:08X}" in info2, info2
    replay(held)
    n = len(rec_h.t)
    cap.wait(lambda fr: sum(m.arbitration_id == 0x220 for m in fr) >= n,
             f"the telemetry of all {n} held-out samples", timeout=2 * WAIT_S)
    err = stop_sim(sim)
    assert f"weights {wfile} loaded: version 1, crc 0x{img.crc:08X}, trained" in err, err
    a, valid, _ = estimates(cap.stop())
    got = rms(a, rec_h.truth[:, 0], valid)
    print(f"held-out with the loaded weights: alpha_r RMS {got:.3g} rad (trained {tail:.3g}, "
          f"untrained {untrained:.3g})")
    assert got <= 2.0 * tail and got < 0.3 * untrained

    # ---- the same weights offline (--weights) give the same estimates -------
    off2 = tmp_path / "loaded.csv"
    run_offline(HOSTSIM, str(held), str(off2), "adaline", 2.0, 1e-5, window=500, lsb_rad=LSB,
                rate_hz=1000, weights=str(wfile))
    o2 = read_estimates(str(off2))
    m = min(len(a), len(o2["alpha_r"]))
    assert np.array_equal(np.float32(o2["alpha_r"][:m]), np.float32(a[:m])), \
        "offline --weights and the simulator loading the same file differ"
