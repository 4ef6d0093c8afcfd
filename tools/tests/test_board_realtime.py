"""The board image in QEMU under a real-time budget, counted in guest
instructions by a TCG plugin (tests/qemu/plumb_rt_plugin.c).

A scripted run over SLCAN: lock-step SENSOR_SAMPLE frames stream all the
time while every parameter that redesigns the estimators is set (window up
to 512), every estimator is selected (and the ADALINE ones trained), the
board streams with telemetry_divider = 1 (full telemetry), and the
configuration is saved and loaded. Each command waits for its RESPONSE by
cmd_seq (a response may come only when a deferred design has completed).
Then QEMU exits and the plugin's counts must show:

- the longest interval between two watchdog reloads (IWDG_KR = 0xAAAA),
  and from the last one to the end, at most 8.4e6 instructions: 50 ms at
  168 MHz even at one cycle per instruction, a tenth of the 500 ms watchdog;
- the sample interrupt never masked (PRIMASK, FAULTMASK, BASEPRI, its NVIC
  enable) for longer than one sample period at 168 MHz and one instruction
  per cycle: 168e6 / rate instructions;
- at least 10 reloads, every mask write decoded, the sample IRQ enabled.

The figures are printed (pytest -s): they are the benchmark quoted in
docs/board.md. Environment: PLUMB_BOARD_ELF (the image, default
build/board-qemu/plumb.elf), PLUMB_RT_PLUGIN (default
build/host-debug/tests/qemu/libplumb_rt_plugin.so), PLUMB_RT_IRQS (the
sample IRQs, default "28,6": TIM2 and EXTI0), PLUMB_RT_PRIO (their priority
byte until the image writes NVIC_IPR, which the plugin follows; default 0,
the reset value), PLUMB_SAMPLE_RATE_HZ (default: the boot banner's, else the
image's build, else 1000). Skipped when qemu-system-arm, the image or the
plugin is missing, unless PLUMB_REQUIRE_QEMU=1 (CI), which makes that a
failure."""
from __future__ import annotations

import math
import os
import random
import re
import shutil
import struct
import subprocess
import time

import pytest

from plumb_tools.cmd import SIM_KEY
from plumb_tools.hostsim import ROOT
from plumb_tools.qemu import DEFAULT_ELF, ESTIMATORS, ID, OP, PARAMS, QEMU, BoardQemu

ELF = os.environ.get("PLUMB_BOARD_ELF", DEFAULT_ELF)
PLUGIN = os.environ.get("PLUMB_RT_PLUGIN", os.path.join(
    ROOT, "build", "host-debug", "tests", "qemu", "libplumb_rt_plugin.so"))
IRQS = [int(x) for x in os.environ.get("PLUMB_RT_IRQS", "28,6").split(",") if x.strip()]
PRIO = int(os.environ.get("PLUMB_RT_PRIO", "0"), 0)  # until the image writes NVIC_IPR

HAVE_PLUGIN = shutil.which(QEMU) is not None and os.path.exists(PLUGIN)
HAVE = HAVE_PLUGIN and os.path.exists(ELF)
if not HAVE and os.environ.get("PLUMB_REQUIRE_QEMU") == "1":
    pytest.fail(f"PLUMB_REQUIRE_QEMU=1 but qemu-system-arm, the board image ({ELF}) or the "
                f"real-time plugin ({PLUGIN}) is missing", pytrace=False)
needs_board = pytest.mark.skipif(not HAVE, reason="needs qemu-system-arm, the board image and "
                                 "the real-time plugin (the host-debug build)")
needs_plugin = pytest.mark.skipif(not HAVE_PLUGIN, reason="needs qemu-system-arm and the "
                                  "real-time plugin (the host-debug build)")

CPU_HZ = 168e6
KICK_BUDGET = 8.4e6  # instructions: 50 ms at 168 MHz, one instruction per cycle
MIN_KICKS = 10
WINDOW = 8           # lock-step samples in flight
STALL_S = 2.0        # no telemetry for this long while streaming: the samples in flight are lost
CMD_TIMEOUT_S = 120.0  # per command: a design in software double under TCG takes a while

# every parameter that redesigns the estimators (params.c: omega_hz .. mu, lsb_rad), with
# values the configuration check accepts; float32-exact
REDESIGN = [("omega_hz", 2.0), ("sigma", 2.0**-16), ("window", 64.0), ("xi", 0.0625),
            ("equilibrium", 1.0), ("equilibrium", 0.0), ("kf_form", 2.0), ("kf_form", 1.0),
            ("q_r", 2.0**-40), ("q_v", 2.0**-40), ("q_r", -1.0), ("q_v", -1.0), ("mu", 0.0625),
            ("lsb_rad", 2.0**-26), ("window", 256.0), ("window", 512.0)]


def sample_rate(console: str = "") -> float:
    """PLUMB_SAMPLE_RATE_HZ, else the boot banner's "sample rate N Hz" or
    "sample rate A/B Hz", else the image's build (CMakeCache.txt), else 1000."""
    if os.environ.get("PLUMB_SAMPLE_RATE_HZ"):
        return float(os.environ["PLUMB_SAMPLE_RATE_HZ"])
    m = re.search(r"sample rate (\d+)(?:/(\d+))? Hz", console)
    if m:
        return int(m.group(1)) / int(m.group(2) or 1)
    cache = os.path.join(os.path.dirname(os.path.abspath(ELF)), "CMakeCache.txt")
    try:
        with open(cache) as f:
            m = re.search(r"^PLUMB_SAMPLE_RATE_HZ:\w+=(\d+)", f.read(), re.M)
        if m:
            return float(m.group(1))
    except OSError:
        pass
    return 1000.0


def parse_reports(path: str) -> list[dict]:
    """The plugin's lines, key=value pairs (plumb_rt_plugin.c, write_report):
    one per phase (sync request), the last one at exit."""
    with open(path) as f:
        lines = [ln for ln in f.read().splitlines() if ln.startswith("plumb_rt ")]
    assert lines and lines[-1].split()[2] == "tag=exit", f"{path}: the plugin wrote no exit report"
    out = []
    for ln in lines:
        d = {}
        for kv in ln.split()[1:]:
            k, v = kv.split("=", 1)
            try:
                d[k] = int(v, 0)
            except ValueError:
                d[k] = v
        out.append(d)
    return out


def where(pc: int) -> str:
    """pc -> 'function (file:line)' with arm-none-eabi-addr2line when there is one."""
    tool = shutil.which("arm-none-eabi-addr2line")
    if not pc or tool is None:
        return f"0x{pc:08x}"
    r = subprocess.run([tool, "-f", "-C", "-e", ELF, f"0x{pc:x}"], capture_output=True, text=True)
    parts = r.stdout.split()
    if len(parts) < 2:
        return f"0x{pc:08x}"
    return f"0x{pc:08x} {parts[0]} ({os.path.basename(parts[1])})"


class Script:
    """One SLCAN connection: lock-step samples stream (at most WINDOW in
    flight, acknowledged by ESTIMATE_INFO.seq) while commands wait for their
    RESPONSE by cmd_seq."""

    def __init__(self, bus, rate: float, sync: str):
        self.bus, self.rate, self.sync = bus, rate, sync
        self.seq = random.randrange(256)
        self.sent = 0          # samples sent
        self.acked = 0         # samples sent before the newest acknowledged one, inclusive
        self.records = 0       # ESTIMATE_INFO frames received
        self.lost = 0          # samples given up on (no telemetry within STALL_S)
        self.responses = {}    # cmd_seq -> (opcode, result, value)
        self.targets = False   # send TRAINING_TARGET frames with each sample
        self.last_progress = time.monotonic()

    def _send(self, arb_id: int, data: bytes):
        import can
        self.bus.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False))

    def _send_sample(self):
        n = self.sent
        t = n / self.rate
        code = int(round(2e5 * math.sin(2 * math.pi * 2.0 * t) + 3e4))
        if self.targets:  # a plausible state: alpha_r, alpha_c, alpha_s
            for comp, v in enumerate((3e4 * 2.0**-26, 2e5 * 2.0**-26, 0.0)):
                self._send(ID["TRAINING_TARGET"], struct.pack("<BHxf", comp, n & 0xFFFF, v))
        self._send(ID["SENSOR_SAMPLE"],
                   struct.pack("<H", n & 0xFFFF) + (code & 0xFFFFFF).to_bytes(3, "little"))
        self.sent += 1

    def _receive(self, timeout: float):
        m = self.bus.recv(timeout)
        if m is None:
            return
        if m.arbitration_id == ID["ESTIMATE_INFO"] and len(m.data) >= 2:
            self.records += 1
            seq = m.data[0] | m.data[1] << 8
            back = (self.sent - 1 - seq) & 0xFFFF  # how far behind the newest sample sent
            if back < WINDOW * 4:
                done = self.sent - back
                if done > self.acked:
                    self.acked = done
                    self.last_progress = time.monotonic()
        elif m.arbitration_id == ID["RESPONSE"] and len(m.data) == 8:
            value = struct.unpack("<f", bytes(m.data[4:8]))[0]
            self.responses[m.data[0]] = (m.data[1], m.data[2], value)

    def pump(self, done, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while not done():
            now = time.monotonic()
            assert now < deadline, f"{what}: not done within {timeout:g} s"
            if self.sent - self.acked >= WINDOW and now - self.last_progress > STALL_S:
                self.lost += self.sent - self.acked  # dropped or never processed: go on
                self.acked = self.sent
                self.last_progress = now
            while self.sent - self.acked < WINDOW:
                self._send_sample()
            self._receive(0.02)

    def stream(self, n: int, timeout: float = 120.0):
        target = self.sent + n
        self.pump(lambda: self.acked >= target, timeout, f"streaming {n} samples")

    def mark(self, tag: str, timeout: float = 60.0):
        """Close a phase: the plugin reports the maxima since the previous
        mark under this tag (its sync file, answered within ~1e6
        instructions)."""
        tmp = self.sync + ".tmp"
        with open(tmp, "w") as f:
            f.write(tag)
        os.replace(tmp, self.sync)
        self.pump(lambda: not os.path.exists(self.sync), timeout, f"phase report {tag}")

    def unlock(self, key: int) -> int:
        """UNLOCK (issue 11): the key's 40 bits as bytes (docs/protocol.md); the result."""
        self.seq = (self.seq + 1) & 0xFF
        seq = self.seq
        self.responses.pop(seq, None)
        self._send(ID["COMMAND"], bytes([seq, OP["UNLOCK"], key >> 32 & 0xFF, 0]) +
                   struct.pack("<I", key & 0xFFFFFFFF))
        self.pump(lambda: seq in self.responses, CMD_TIMEOUT_S, "UNLOCK")
        return self.responses.pop(seq)[1]

    def command(self, op: str, index: int = 0, value: float = 0.0) -> tuple[int, float]:
        self.seq = (self.seq + 1) & 0xFF
        seq = self.seq
        self.responses.pop(seq, None)
        self._send(ID["COMMAND"], bytes([seq, OP[op], index, 0]) + struct.pack("<f", value))
        self.pump(lambda: seq in self.responses, CMD_TIMEOUT_S, f"{op} {index} {value:g}")
        opcode, result, got = self.responses.pop(seq)
        assert opcode == OP[op], (op, opcode)
        return result, got


def run_script(s: Script) -> dict:
    """The scripted run; each step is one phase of the plugin's report."""
    out = {"refused": []}

    def step(tag, op, index=0, value=0.0, n=50, ok=(0,)):
        res, _ = s.command(op, index, value)
        if res not in ok:
            out["refused"].append((tag, res))
        s.stream(n)
        s.mark(tag)
        return res

    # the maintenance mode, with the QEMU image's key (issue 11, docs/security.md): each
    # privileged command below keeps it open (60 s of the board's clock after the last)
    assert s.unlock(SIM_KEY) == 0
    step("GET_VERSION", "GET_VERSION", n=300)
    step("telemetry_divider:1", "SET_PARAM", PARAMS.index("telemetry_divider"), 1.0)
    # every redesigning parameter, then every estimator with the heaviest designs under it
    for name, value in REDESIGN:
        step(f"{name}:{value:g}", "SET_PARAM", PARAMS.index(name), value)
    for est in ESTIMATORS:
        step(f"select:{est}", "SELECT_ESTIMATOR", 0, ESTIMATORS.index(est), n=100)
        for name, value in (("window", 0.0), ("window", 512.0)):  # 0: one period (500)
            step(f"{est}:{name}:{value:g}", "SET_PARAM", PARAMS.index(name), value)
        if est.startswith("adaline"):
            step(f"{est}:TRAIN_START", "TRAIN_START", n=0)
            s.targets = True
            s.stream(300)
            s.targets = False
            step(f"{est}:TRAIN_STOP", "TRAIN_STOP")
    # full telemetry: one ESTIMATE, OSC_STATE and ESTIMATE_INFO per sample
    step("telemetry_divider:1", "SET_PARAM", PARAMS.index("telemetry_divider"), 1.0, n=0)
    records = s.records
    s.stream(3000, timeout=300.0)
    out["full"] = s.records - records
    s.mark("full_telemetry")
    # storage (QEMU's flash is ROM: a save may report STORAGE_ERROR; the timing counts)
    out["save"] = step("SAVE_CONFIG", "SAVE_CONFIG", n=200, ok=(0, 6))
    out["load"] = step("LOAD_CONFIG", "LOAD_CONFIG", n=200, ok=(0, 6))
    step("GET_PARAM:window", "GET_PARAM", PARAMS.index("window"))  # still answering
    return out


@needs_board
def test_realtime_scripted_run(tmp_path):
    report, sync = tmp_path / "rt.txt", tmp_path / "rt.sync"
    args = (f"{PLUGIN},out={report},sync={sync}," + ",".join(f"irq={i}" for i in IRQS) +
            f",prio={PRIO}")
    t0 = time.monotonic()
    failure = None
    with BoardQemu(console=str(tmp_path / "console.log"), extra_args=["-plugin", args]) as q:
        rate = sample_rate(q.console_text())
        period = CPU_HZ / rate  # instructions in one sample period
        s = Script(q.bus, rate, str(sync))
        try:
            res = run_script(s)
        except AssertionError as e:  # report what the plugin saw up to here, then fail
            failure, res = e, {}
        console = q.console_text()
    wall = time.monotonic() - t0
    lines = parse_reports(str(report))
    r, phases = lines[-1], lines[:-1]
    worst_kick = max(lines, key=lambda d: d["phase_kick_max"])
    worst_mask = max(lines, key=lambda d: d["phase_mask_max"])
    kick_worst = max(r["kick_max"], r["kick_last_to_exit"])
    print(f"\nrealtime (QEMU, plumb_rt plugin, {rate:g} Hz; {wall:.0f} s wall): {r['insns']:.3g} "
          f"instructions, {len(phases)} phases, {s.sent} samples sent ({s.lost} lost), "
          f"{res.get('full')} telemetry records at divider 1, save {res.get('save')} / load "
          f"{res.get('load')}")
    print(f"  watchdog: {r['kicks']} reloads, longest interval {r['kick_max']:.4g} instructions "
          f"({r['kick_max'] / CPU_HZ * 1e3:.3g} ms at 168 MHz; budget {KICK_BUDGET:.3g}) in "
          f"{worst_kick['tag']}, last to exit {r['kick_last_to_exit']:.4g}")
    print(f"  sample IRQ {IRQS} masked at most {r['mask_max']:.4g} instructions "
          f"({r['mask_max'] / period * 100:.3g} % of a {period:.0f}-instruction period; "
          f"{r['mask_max_cause']} in {worst_mask['tag']}, from {where(r['mask_max_start_pc'])} to "
          f"{where(r['mask_max_end_pc'])}); primask {r['mask_primask']:.4g}, basepri "
          f"{r['mask_basepri']:.4g}, nvic {r['mask_nvic']:.4g}; {r['mask_events']} mask "
          f"instructions, {r['nvic_writes']} NVIC writes, {r['unknown']} undecoded")
    print("  worst phases (instructions): " + "; ".join(
        f"{d['tag']} kick {d['phase_kick_max']:.3g} mask {d['phase_mask_max']:.3g}"
        for d in sorted(lines, key=lambda d: -d["phase_kick_max"])[:6]))
    if failure is not None:
        raise AssertionError(f"{failure} (after phase {phases[-1]['tag'] if phases else '-'}; "
                             f"{s.sent} samples sent, {s.records} records; console: "
                             f"{console[-600:]!r})") from failure

    assert not res["refused"], f"commands refused (result codes): {res['refused']}"
    assert res["full"] >= 2500, f"full telemetry: only {res['full']} records for 3000 samples"
    assert r["armed"] == 1, "the sample IRQ was never seen enabled: the mask measurement is void"
    assert r["unknown"] == 0, (f"{r['unknown']} mask writes the plugin could not decode, the first "
                               f"at {where(r['unknown_pc'])}")
    assert r["kicks"] >= MIN_KICKS, f"only {r['kicks']} watchdog reloads"
    assert kick_worst <= KICK_BUDGET, (
        f"{kick_worst:.4g} instructions without a watchdog reload (budget {KICK_BUDGET:.3g}: 50 ms "
        f"at 168 MHz), in phase {worst_kick['tag']}")
    assert r["mask_max"] <= period, (
        f"sample interrupt masked for {r['mask_max']:.4g} instructions, more than one sample "
        f"period ({period:.0f}): {r['mask_max_cause']} in phase {worst_mask['tag']}, from "
        f"{where(r['mask_max_start_pc'])} to {where(r['mask_max_end_pc'])}")


SELFTEST = os.path.join(ROOT, "tests", "qemu", "rt_selftest.S")


@needs_plugin
def test_plugin_counts_a_known_program(tmp_path):
    """The plugin on a guest program whose instruction counts are known
    (tests/qemu/rt_selftest.S, which states them): reloads, PRIMASK,
    BASEPRI, BASEPRI_MAX, an NVIC disable whose value is only known across a
    block QEMU splits at a device access, an undecodable one, phases."""
    gcc = shutil.which("arm-none-eabi-gcc")
    if gcc is None:
        if os.environ.get("PLUMB_REQUIRE_QEMU") == "1":
            pytest.fail("PLUMB_REQUIRE_QEMU=1 but arm-none-eabi-gcc is missing")
        pytest.skip("needs arm-none-eabi-gcc")
    elf, report = tmp_path / "selftest.elf", tmp_path / "rt.txt"
    subprocess.run([gcc, "-mcpu=cortex-m4", "-mthumb", "-nostdlib", "-nostartfiles",
                    "-Wl,--section-start=.text=0x08000000", "-Wl,-e,reset", "-o", str(elf),
                    SELFTEST], check=True)
    subprocess.run([QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                    "-icount", "shift=0,sleep=off",
                    "-semihosting-config", "enable=on,target=native", "-kernel", str(elf), "-plugin",
                    f"{PLUGIN},out={report},irq=28,mark=0x20000000"],
                   check=True, timeout=60, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    lines = parse_reports(str(report))
    r = lines[-1]
    assert [d["phase_mask_max"] for d in lines[:5]] == [2002, 3003, 1005, 4003, 1402]
    assert (r["kicks"], r["kick_unknown"], r["kick_first"], r["kick_max"],
            r["kick_last_to_exit"]) == (4, 3, 13, 6019, 8)
    assert (r["mask_max"], r["mask_max_cause"], r["mask_primask"], r["mask_basepri"],
            r["mask_nvic"], r["mask_events"]) == (4003, "nvic", 2002, 3003, 4003, 9)
    assert lines[0]["phase_kick_max"] == 6002 and lines[5]["phase_kick_max"] == 5414
    assert r["carried"] == 1 and r["restored"] == 1
    assert r["unknown"] == 1 and r["unknown_pc"] > 0x08000000
    assert r["armed"] == 1 and r["mask_open"] == 0
