"""The board image in QEMU (netduinoplus2), driven over its SLCAN link with
python-can's slcan interface: configured by COMMAND frames, fed a recording
as SENSOR_SAMPLE frames (lock-step: one sample ISR per frame), its telemetry
decoded with cantools, and held against plumb-hostsim offline on the same
codes: bit-identical for the fixed-point estimators, within a stated
tolerance for float32 (the host's x86 dot product and the board's portable
loop round differently).

Skipped when qemu-system-arm or the image (build/board-qemu/plumb.elf) is
missing, unless PLUMB_REQUIRE_QEMU=1 (CI), which makes that a failure."""
from __future__ import annotations

import os
import shutil
import struct
import time

import cantools
import numpy as np
import pytest

from plumb_tools.hostsim import ROOT, find_hostsim, run_offline
from plumb_tools import isr_bench
from plumb_tools.cmd import SIM_KEY, format_key
from plumb_tools.qemu import DEFAULT_ELF, ESTIMATORS, ID, PARAMS, QEMU, BoardQemu, command
from plumb_tools.recording import read_estimates

HAVE = shutil.which(QEMU) is not None and os.path.exists(os.environ.get("PLUMB_BOARD_ELF", DEFAULT_ELF))
if not HAVE and os.environ.get("PLUMB_REQUIRE_QEMU") == "1":
    pytest.fail("PLUMB_REQUIRE_QEMU=1 but qemu-system-arm or the board image is missing",
                pytrace=False)
pytestmark = pytest.mark.skipif(not HAVE, reason="needs qemu-system-arm and build/board-qemu/plumb.elf")

# values exactly representable in float32 (SET_PARAM carries binary32)
OMEGA_HZ, SIGMA, WINDOW, LSB = 2.0, 2.0**-16, 200, 2.0**-26
# the Kalman filter's q_r = q_v for a memory of 32 samples (sigma^2 (2/32)^2 = 2^-40,
# exact in binary32): short, so that it reaches its steady gains (the default
# memory, 16 periods, is 7800 samples here)
KF_Q = SIGMA**2 * (2 / 32) ** 2
N = 2000  # the Kalman filters reach their steady gains within this
FS = 2.0**23 * LSB  # rad
DB = cantools.database.load_file(os.path.join(ROOT, "tools", "plumb.dbc"))
V = "%d.%d" % __import__("plumb_tools.busio", fromlist=["dbc_protocol"]).dbc_protocol(DB)


def recording(path, rate_hz):
    """Codes near full scale (a 2.1 Hz oscillation against the 2 Hz model, so
    that training has something to learn) and float32 training targets
    referenced to t = 0 with the model's w (osc.h)."""
    rng = np.random.default_rng(7)
    t = np.arange(N) / rate_hz
    wt, w1, a = 2 * np.pi * 2.1, 2 * np.pi * OMEGA_HZ, 0.75 * FS
    angle = 0.1 * FS + a * np.sin(wt * t + 0.4) + SIGMA * rng.standard_normal(N)
    code = np.clip(np.floor(angle / LSB + 0.5), -2**23, 2**23 - 1).astype(np.int64)
    u, v = a * np.sin(wt * t + 0.4), a * wt / w1 * np.cos(wt * t + 0.4)
    truth = np.stack([np.full(N, 0.1 * FS), u * np.cos(w1 * t) - v * np.sin(w1 * t),
                      u * np.sin(w1 * t) + v * np.cos(w1 * t)], axis=1).astype(np.float32)
    with open(path, "w") as f:
        f.write("t_s,code,true_alpha_r,true_alpha_c,true_alpha_s\n")
        for ti, c, tr in zip(t, code, truth):
            f.write(f"{ti:.9f},{c},{tr[0]:.9g},{tr[1]:.9g},{tr[2]:.9g}\n")
    return code, truth


def unlock(bus):
    """The maintenance mode (issue 11) with the QEMU image's key (its fixed
    device ID's, docs/security.md): open 60 s after each privileged command."""
    from plumb_tools.busio import Protocol
    from plumb_tools.cmd import Node
    from plumb_tools.qemu import _DB
    res, _ = Node(bus, Protocol(_DB, 0), 10.0).unlock(SIM_KEY)
    assert res == 0, res


def configure(bus, estimator, window, **more):
    unlock(bus)
    for name, value in (("lsb_rad", LSB), ("sigma", SIGMA), ("omega_hz", OMEGA_HZ),
                        ("window", window), *more.items()):
        res, now = command(bus, "SET_PARAM", PARAMS.index(name), value)
        assert res == 0 and now == value, (name, res, now)
    res, _ = command(bus, "SELECT_ESTIMATOR", 0, ESTIMATORS.index(estimator))
    assert res == 0


def replay(bus, codes, targets=None, window=16):
    """Send every sample (after its three TRAINING_TARGET frames when
    targets are given), collect (alpha_r, alpha_c, alpha_s, valid, the
    decoded ESTIMATE_INFO) per seq."""
    import can
    out = {}
    pending = {}
    sent = 0
    while len(out) < len(codes):
        while sent < len(codes) and sent - len(out) < window:
            c = int(codes[sent])
            if targets is not None:
                for comp in range(3):
                    tdata = struct.pack("<BHxf", comp, sent & 0xFFFF, float(targets[sent][comp]))
                    bus.send(can.Message(arbitration_id=ID["TRAINING_TARGET"], data=tdata,
                                         is_extended_id=False))
            data = struct.pack("<H", sent & 0xFFFF) + (c & 0xFFFFFF).to_bytes(3, "little")
            bus.send(can.Message(arbitration_id=ID["SENSOR_SAMPLE"], data=data, is_extended_id=False))
            sent += 1
        m = bus.recv(5.0)
        assert m is not None, f"telemetry stopped after {len(out)} of {len(codes)} samples"
        base = m.arbitration_id
        if base in (ID["ESTIMATE"], ID["OSC_STATE"]):
            pending.update(DB.decode_message(base, m.data))
        elif base == ID["ESTIMATE_INFO"]:
            info = DB.decode_message(base, m.data, decode_choices=False)
            out[info["seq"]] = (pending["alpha_r"], pending["alpha_c"], pending["alpha_s"], info["valid"],
                                info)
            pending = {}
    return out


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    d = tmp_path_factory.mktemp("qemu")
    with BoardQemu(console=str(d / "console.log")) as q:
        yield q


def test_hsi_keeps_can_off_and_says_why(board):
    """QEMU's RCC never reports HSE ready, so the image runs on the HSI: it
    must not start CAN with out-of-tolerance bit timing, and must say so on
    the console and in STATUS (clock_fault, can_down)."""
    con = board.console_text()
    assert "on HSI" in con and "CAN: off: on HSI" in con, con
    status = DB.get_message_by_name("STATUS")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        m = board.bus.recv(timeout=1.0)
        if m is None or m.arbitration_id != status.frame_id:
            continue
        s = status.decode(m.data, decode_choices=False)
        if s["page"] == 0:
            assert s["clock_fault"] == 1 and s["can_down"] == 1, s
            return
    pytest.fail("no STATUS page 0 within 60 s")


@pytest.mark.parametrize("estimator", ["lsq-q31", "kf-q31", "adaline-q31", "adaline-q31+train",
                                       "ekf-q31", "lsq", "kf", "ekf"])
def test_board_matches_offline(board, tmp_path, estimator):
    train = estimator.endswith("+train")
    estimator = estimator.removesuffix("+train")
    rec = tmp_path / "rec.csv"
    rate_hz = board.sample_rate_hz()  # the board's dt is its ADC's (976.5625 Hz by default)
    codes, truth = recording(rec, rate_hz)
    est = tmp_path / "est.csv"
    window = WINDOW
    kf = {"q_r": KF_Q, "q_v": KF_Q} if estimator.startswith("kf") else {}
    run_offline(find_hostsim(), str(rec), str(est), estimator, OMEGA_HZ, SIGMA, window=window,
                lsb_rad=LSB, rate_hz=rate_hz, train=train, **kf)
    ref = read_estimates(str(est))
    configure(board.bus, estimator, window, **kf)
    if train:
        assert command(board.bus, "TRAIN_START")[0] == 0
    t0 = time.monotonic()
    got = replay(board.bus, codes, truth if train else None)
    if train:
        assert command(board.bus, "TRAIN_STOP")[0] == 0
    rate = N / (time.monotonic() - t0)
    assert sorted(got) == list(range(N))
    b = np.array([got[i][:3] for i in range(N)], dtype=np.float32)
    valid = np.array([got[i][3] for i in range(N)])
    r = np.stack([ref["alpha_r"], ref["alpha_c"], ref["alpha_s"]], axis=1).astype(np.float32)
    assert (valid == ref["valid"]).all()
    if estimator.endswith("-q31"):
        diff = np.flatnonzero((b != r).any(axis=1))
        assert diff.size == 0, f"first difference at sample {diff[0]}: board {b[diff[0]]}, offline {r[diff[0]]}"
        if train:  # the weights moved: training changed the estimates
            plain = tmp_path / "plain.csv"
            run_offline(find_hostsim(), str(rec), str(plain), estimator, OMEGA_HZ, SIGMA,
                        window=WINDOW, lsb_rad=LSB, rate_hz=rate_hz)
            assert (read_estimates(str(plain))["alpha_r"] != ref["alpha_r"]).any()
        print(f"{estimator}{' training' if train else ''}: {N} samples bit-identical ({rate:.0f} samples/s through QEMU)")
    else:
        worst = np.abs(b - r).max() / FS
        # stated tolerance: 1e-6 of full scale (8 LSB) for float32
        assert worst <= 1e-6, f"{estimator}: worst |board - offline| = {worst:.3g} of full scale"
        print(f"{estimator}: worst |board - offline| = {worst:.3g} of full scale")


PLUMB_EST_VALID, PLUMB_EST_RANGE, PLUMB_EST_REJECTED = 1 << 0, 1 << 6, 1 << 8  # types.h
# codes for the unstable case: full scale 2^23 LSB = 0.5 rad, beyond the ekf's
# alpha_v_max (0.2 rad), so the state leaves the range before the codes clip
# (at 2^-26, or the default 1e-8 rad: 0.084 rad, they clip first and the
# clipped codes are rejected, never reaching the filter)
LSB_UNSTABLE = 2.0**-24


def test_board_ekf_q31_unstable_out_of_range_matches_offline(board, tmp_path):
    """ekf-q31 with the unstable equilibrium (SET_PARAM equilibrium =
    unstable) on an unstable recording (plumb-gen unstable --amp 1e-6
    --omega-offset-pct 2 --duration-s 1.6, at the board's rate) whose state
    leaves the linear model's interval before the end: the board's
    ESTIMATE_INFO out_of_range is set on exactly the samples where
    plumb-hostsim offline's estimate has PLUMB_EST_RANGE (its flags
    column), its estimates and valid bit for bit as offline's (protocol
    1.6)."""
    from plumb_tools.gen import scenario_params
    from plumb_tools.model import generate
    rate_hz = board.sample_rate_hz()
    t, angle, truth = generate(scenario_params("unstable", amp=1e-6, omega_offset_pct=2.0,
                                               duration_s=1.6, rate_hz=rate_hz))
    codes = np.clip(np.floor(angle / LSB_UNSTABLE + 0.5), -2**23, 2**23 - 1).astype(np.int64)
    rec, est = tmp_path / "unstable.csv", tmp_path / "est.csv"
    with open(rec, "w") as f:
        f.write("t_s,code,true_alpha_r,true_alpha_c,true_alpha_s\n")
        for ti, c, tr in zip(t, codes, truth):
            f.write(f"{ti:.9f},{c},{tr[0]:.9g},{tr[1]:.9g},{tr[2]:.9g}\n")
    run_offline(find_hostsim(), str(rec), str(est), "ekf-q31", OMEGA_HZ, SIGMA,
                equilibrium="unstable", lsb_rad=LSB_UNSTABLE, rate_hz=rate_hz)
    ref = read_estimates(str(est))
    assert "flags" in ref, "plumb-hostsim offline wrote no flags column"
    flags = ref["flags"].astype(np.int64)
    n = len(codes)
    want = (flags & PLUMB_EST_RANGE) != 0
    # the scenario: in range at first, out of it before the end, while the
    # codes still fit (the rails come after and are rejected)
    first = int(np.argmax(want))
    assert want.any() and first > n // 2, "the state never left the range"
    assert not (flags[:first] & PLUMB_EST_REJECTED).any()
    unlock(board.bus)
    try:
        for name, value in (("lsb_rad", LSB_UNSTABLE), ("sigma", SIGMA), ("omega_hz", OMEGA_HZ),
                            ("equilibrium", 1.0)):
            res, now = command(board.bus, "SET_PARAM", PARAMS.index(name), value)
            assert res == 0 and now == value, (name, res, now)
        res, _ = command(board.bus, "SELECT_ESTIMATOR", 0, ESTIMATORS.index("ekf-q31"))
        assert res == 0
        got = replay(board.bus, codes)
    finally:  # the module's board: the stable equilibrium back for the other tests
        unlock(board.bus)
        assert command(board.bus, "SET_PARAM", PARAMS.index("equilibrium"), 0.0)[0] == 0
    assert sorted(got) == list(range(n))
    out_of_range = np.array([got[i][4]["out_of_range"] for i in range(n)]) != 0
    diff = np.flatnonzero(out_of_range != want)
    assert diff.size == 0, (f"sample {diff[0]}: board out_of_range {int(out_of_range[diff[0]])}, "
                            f"offline flags {flags[diff[0]]:#x}")
    assert (np.array([got[i][3] for i in range(n)]) == ref["valid"]).all()
    assert (np.array([got[i][4]["valid"] for i in range(n)]) == (flags & PLUMB_EST_VALID != 0)).all()
    b = np.array([got[i][:3] for i in range(n)], dtype=np.float32)
    r = np.stack([ref["alpha_r"], ref["alpha_c"], ref["alpha_s"]], axis=1).astype(np.float32)
    same = (b == r) | (np.isnan(b) & np.isnan(r))  # rejected samples: NaN on both sides
    bad = np.flatnonzero(~same.all(axis=1))
    assert bad.size == 0, f"first difference at sample {bad[0]}: board {b[bad[0]]}, offline {r[bad[0]]}"
    print(f"ekf-q31 unstable: out of range on samples {first}..{np.flatnonzero(want)[-1]} "
          f"({int(want.sum())} of {n}), board = offline bit for bit")


def test_isr_bench_prints_every_estimator():
    """Every estimator and variant at K = 64, 256, 512, each call timed: no
    row above 1.25 x its mean, none above the cost model (plumb/cost.h)."""
    elf = os.path.join(os.path.dirname(os.environ.get("PLUMB_BOARD_ELF", DEFAULT_ELF)),
                       "plumb-isr-bench.elf")
    b = isr_bench.run(elf)
    assert abs(b.cal - 1e9 / 168e6) < 0.01  # -icount shift=0 against a 168 MHz SysTick
    names = {(r.name, r.k) for r in b.rows}
    for k in (64, 256, 512):
        for e in ESTIMATORS + ["adaline+train", "adaline-q31+train", "kf+steady"]:
            assert (e, k) in names
        # the whole ISR with the companion ekf beside a window estimator, measured
        isr = {(r.name, r.k) for r in b.isr}
        for e in ("lsq", "adaline", "lsq-q31", "adaline-q31"):
            assert (e + "+companion", k) in isr
    print(isr_bench.table(b))
    assert not isr_bench.failures(b), isr_bench.failures(b)
    # the Cortex-M4 NLMS kernels give the host C twins' bits (tests/board/nlms_check.h)
    assert set(b.checks) >= {64, 256, 512}
    nc = isr_bench.find_nlms_check()
    if nc:
        bad = isr_bench.check_failures(b, isr_bench.host_checks(nc, sorted(b.checks)))
        assert not bad, bad


def test_tools_over_slcan(tmp_path):
    """plumb-cmd and plumb-monitor reach the board through python-can's slcan
    interface on QEMU's socket, one connection after the other."""
    import subprocess
    import sys
    bindir = os.path.dirname(sys.executable)
    with BoardQemu(console=str(tmp_path / "console.log"), connect=False) as q:
        url = f"socket://127.0.0.1:{q.port}"

        def cmd(*a):  # --key: the QEMU image's (issue 11)
            r = subprocess.run([os.path.join(bindir, "plumb-cmd"), "--slcan", url, "--timeout", "30",
                                "--key", format_key(SIM_KEY), *a],
                               capture_output=True, text=True, timeout=60)
            return r.returncode, r.stdout + r.stderr
        rc, out = cmd("version")
        assert rc == 0 and f"firmware 0.1.0, protocol {V} (DBC: {V})" in out, out
        assert cmd("set", "window", "321")[0] == 0
        rc, out = cmd("get", "window")
        assert rc == 0 and "window = 321" in out
        rc, out = cmd("set", "mu", "3")
        assert rc == 13 and "OUT_OF_RANGE" in out
        rc, out = cmd("save")  # the two-slot store on the emulated flash (QEMU's is ROM)
        assert rc == 0 and "save" in out, out
        r = subprocess.run([os.path.join(bindir, "plumb-monitor"), "--slcan", url, "--headless",
                            "--duration-s", "2.5"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert f"protocol  {V} (DBC {V})" in r.stdout and "estimator / mode  lsq / RUN" in r.stdout
