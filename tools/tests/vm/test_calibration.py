"""The calibration workflow of docs/calibration.md on a real bus (vcan),
end to end: replay a training recording of an instrument with reference
frames, train ADALINE in the simulator, save the weights, restart the
simulator, and show that the weights it loads give the trained accuracy
on a held-out recording of the same instrument.

DRAFT (issue 10, phase 1). Part A runs today, with the hooks that exist:
training with all three targets from the bus (TRAIN_START + plumb-replay
--targets), the stopping rule seen in ESTIMATE_INFO, the accuracy gained.
Part B needs the hooks listed in docs/calibration.md ("Hooks"): the ekf
teacher (TRAIN_START value 1, plumb-replay --targets alpha_r), the
training and weights STATUS pages, SAVE_WEIGHTS, the boot load and
`plumb-hostsim run --weights FILE`; until they are all there it is
skipped, naming the ones missing. Thresholds: from the offline runner on
the same scenario (w 2 % off the nominal: the least-squares start leaks the
oscillation into alpha_r, 1.4e-5 rad RMS; trained 1.4e-6), to be confirmed
when part B first runs.
"""
from __future__ import annotations

import os
import subprocess
import sys

import cantools
import numpy as np
import pytest

from plumb_tools import gen, weights
from plumb_tools.hostsim import run_offline
from plumb_tools.recording import read_estimates, read_recording

sys.path.insert(0, os.path.dirname(__file__))
from test_bus import (BIN, HOSTSIM, IFACE, LSB, WAIT_S, Capture, end_leftovers,  # noqa: E402
                      f32, start_sim, stop_sim)

assert end_leftovers  # autouse here too
pytestmark = pytest.mark.skipif(
    not IFACE or not os.path.exists(f"/sys/class/net/{IFACE or 'none'}"),
    reason="needs PLUMB_CAN_IFACE (a vcan interface that is up); see tests/vm/run.sh")
ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "..")
DBC = os.path.join(ROOT, "tools", "plumb.dbc")
SIM = ["--lockstep", "--estimator", "adaline", "--omega-hz", "2", "--sigma", "1e-5",
       "--window", "500", "--lsb-rad", str(LSB), "--rate-hz", "1000"]
# one instrument (w 2 % above the nominal 2 Hz): a training run on the stand
# and a held-out run (another alpha_r, phase and noise)
TRAIN = ["w-offset", "--duration-s", "6", "--seed", "1", "--alpha-r", "1e-3"]
HELD = ["w-offset", "--duration-s", "4", "--seed", "2", "--alpha-r", "2.5e-3",
        "--phase-deg", "120"]


def missing_hooks() -> list[str]:
    db = cantools.database.load_file(DBC)
    ops = {str(v) for v in db.get_message_by_name("COMMAND").get_signal_by_name("opcode")
           .choices.values()}
    sigs = {s.name for s in db.get_message_by_name("STATUS").signals}
    miss = [f"opcode {o}" for o in ("TRAIN_ABORT", "SAVE_WEIGHTS", "LOAD_WEIGHTS") if o not in ops]
    miss += [f"STATUS {s}" for s in ("train_updates", "train_err_r", "weights_version",
                                     "weights_crc") if s not in sigs]
    helptext = subprocess.run([HOSTSIM, "run", "--help"], capture_output=True, text=True)
    if "--weights" not in helptext.stdout + helptext.stderr:
        miss.append("plumb-hostsim run --weights FILE")
    return miss


def tool(name, *args, timeout=1200):
    return subprocess.run([os.path.join(BIN, name), *args], capture_output=True, text=True,
                          timeout=timeout)


def cmd(*args):
    r = tool("plumb-cmd", "--can", IFACE, "--timeout", "60", *args)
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
    run_offline(HOSTSIM, str(held), str(off), "adaline", 2.0, 1e-5, window=500, lsb_rad=LSB)
    o = read_estimates(str(off))
    untrained = rms(o["alpha_r"], rec_h.truth[:, 0], o["valid"] > 0)

    hooks = missing_hooks()
    wfile = tmp_path / "weights.bin"
    sim_args = SIM + (["--weights", str(wfile)] if not hooks else [])

    # ---- part A: train (runs today) ------------------------------------------
    cap = Capture([{"can_id": 0x200, "can_mask": 0x7C0}])
    sim = start_sim(*sim_args)
    rc, out = cmd("train", "start", "ekf" if not hooks else "bus")
    assert rc == 0, out
    replay(tr, "--targets", "alpha_r" if not hooks else "all")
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

    if hooks:
        stop_sim(sim)
        pytest.skip("part B (save, restart, load, held-out accuracy) needs the hooks of "
                    "docs/calibration.md: missing " + ", ".join(hooks))

    # ---- part B: save, restart, load, held-out accuracy (needs the hooks) -----
    rc, out = cmd("train", "status", "--wait", "600")
    assert rc == 0, out
    rc, out = cmd("train", "save")
    assert rc == 0, out
    rc, info = cmd("weights", "info")
    assert rc == 0 and "(saved)" in info, info
    img = weights.read(str(wfile))  # the simulator's file, atomically written
    assert img.trained and img.variant == "adaline" and img.window == 500
    assert f"crc 0x{img.crc:08X}" in info and f"version {img.version}" in info
    stop_sim(sim)

    cap = Capture([{"can_id": 0x200, "can_mask": 0x7C0}])
    sim = start_sim(*sim_args)  # the same file: loaded at boot
    rc, info2 = cmd("weights", "info")
    assert rc == 0 and "loaded at boot" in info2 and f"crc 0x{img.crc:08X}" in info2, info2
    replay(held)
    n = len(rec_h.t)
    cap.wait(lambda fr: sum(m.arbitration_id == 0x220 for m in fr) >= n,
             f"the telemetry of all {n} held-out samples", timeout=2 * WAIT_S)
    stop_sim(sim)
    a, valid, _ = estimates(cap.stop())
    got = rms(a, rec_h.truth[:, 0], valid)
    print(f"held-out with the loaded weights: alpha_r RMS {got:.3g} rad (trained {tail:.3g}, "
          f"untrained {untrained:.3g})")
    assert got <= 2.0 * tail and got < 0.3 * untrained
