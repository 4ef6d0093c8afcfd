"""Worst-case cost of the sample ISR's estimators on the Cortex-M4: per
estimator and variant, at K = 64, 256, 512 (and the firmware's largest K),
the mean and the maximum instructions per ``_step`` call, counted in QEMU,
with a Cortex-M4 cycle estimate, the share of a 1 kHz and a 4 kHz sample
period at 168 MHz and the firmware's cost-model bound (plumb/cost.h).

    plumb-isr-bench [--elf build/board-qemu/plumb-isr-bench.elf] [--json FILE]

The image (tests/board/isr_bench_main.c: the board build's estimator
library, the bench's own instances) runs under ``-icount shift=0,sleep=off``
(one instruction per virtual nanosecond) and reads SysTick around EVERY call,
over at least two windows (N = max(2 K, 256) calls after the window is full,
or after the Kalman gains are steady for the +steady rows); the harness (the
two reads and the call) is subtracted. M4 cycles = max instructions x the
CPI of the variant's dominant code (cost.h: Cortex-M4 TRM timings).

Fails (exit 1) when any row's maximum exceeds 1.25 x its mean (a
once-per-window spike), or when max x CPI exceeds the cost model's bound for
the row (the model went stale: refit firmware/src/cost.c). The rows with a
worst-case target (TARGETS: ekf 700, ekf-q31 1000 instructions, also with
a step detected inside the timed calls: ekf+step, ekf-q31+step) show it in a
last column, with "over" when the measured maximum exceeds it, and fail
(exit 1) then. Exit 3: the bench
could not run (no QEMU, no image, a fault, a timeout); 2: usage.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field

from .hostsim import ROOT
from .qemu import QEMU

DEFAULT_ELF = os.path.join(ROOT, "build", "board-qemu", "plumb-isr-bench.elf")
SYSCLK_HZ = 168e6
RATES_HZ = (1000, 4000)
SPIKE = 1.25  # largest allowed max / mean
# CMSIS-DSP's single-output NLMS, 64 taps, block size 1, -O2, counted the
# same way (figures given in issue 4, not measured here).
CMSIS = {"arm_lms_norm_f32": 867, "arm_lms_norm_q31": 1690, "arm_lms_norm_q15": 920}
# Worst-case instructions per `_step` call (issue 10): printed beside the
# measured maximum; a row above its target fails the bench, as a row above
# the cost model's bound does.
TARGETS = {"ekf": 700, "ekf-q31": 1000, "ekf+step": 700, "ekf-q31+step": 1000}


@dataclass
class Row:
    name: str
    k: int
    n: int         # calls timed
    mean: float    # instructions per call
    max: float     # the largest call
    max_at: int    # its index
    bound: int     # the cost model's step bound, M4 cycles
    cpi: float     # the model's cycles per instruction for this variant

    def __getitem__(self, i):  # (name, K, ...) like the tuples of old
        return (self.name, self.k, self.n, self.mean, self.max)[i]

    @property
    def cycles(self) -> float:
        return self.max * self.cpi

    @property
    def spike(self) -> float:
        return self.max / self.mean if self.mean > 0 else float("inf")


@dataclass
class IsrRow:  # the whole-ISR hook's rows (tests/board/isr_bench.h), when present
    name: str
    k: int
    n: int
    mean: float
    max: float
    bound: int


@dataclass
class Bench:
    cal: float
    harness: float
    parts: dict
    rows: list
    isr: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    safety: float = 0.0
    overhead: int = 0
    checks: dict = field(default_factory=dict)  # K -> the NLMS kernel digest (nlms_check.h)


def run(elf: str = DEFAULT_ELF, timeout: float = 600.0) -> Bench:
    """Boot the image and parse its console."""
    if shutil.which(QEMU) is None:
        raise FileNotFoundError(f"{QEMU} not found (apt-get install qemu-system-arm)")
    if not os.path.exists(elf):
        raise FileNotFoundError(f"{elf}: build it with cmake --preset board-qemu && "
                                "cmake --build build/board-qemu")
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "console.txt")
        open(out, "w").close()  # there before QEMU opens it: read from the first poll
        p = subprocess.Popen([QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                              "-icount", "shift=0,sleep=off", "-kernel", elf,
                              "-serial", "null", "-serial", f"file:{out}"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + timeout
        text = ""
        try:
            while "BENCH DONE" not in text:
                if "BENCH FAULT" in text:
                    raise RuntimeError(f"the image faulted; console:\n{text}")
                if p.poll() is not None:
                    raise RuntimeError(f"QEMU exited: {p.stderr.read().decode(errors='replace')}")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no 'BENCH DONE' within {timeout} s; got:\n{text}")
                time.sleep(0.2)
                with open(out, errors="replace") as f:
                    text = f.read()
        finally:
            p.terminate()
            p.wait(timeout=10)
    return parse(text)


def parse(text: str) -> Bench:
    cal = float(re.search(r"BENCH calibration ([0-9.]+)", text).group(1))
    harness = float(re.search(r"BENCH harness ([0-9.]+)", text).group(1))
    m = re.search(r"BENCH model safety (\d+) overhead (\d+)", text)
    parts = {k: int(v) for k, v in re.findall(r"(\w+(?:\(\d+\))?) (\d+)",
                                              re.search(r"BENCH part (.*)", text).group(1))}
    rows = [Row(g[0], int(g[1]), int(g[2]), int(g[3]) / 10, int(g[4]) / 10, int(g[5]), int(g[6]),
                int(g[7]) / 100)
            for g in re.findall(r"^BENCH row (\S+) (\d+) (\d+) (\d+) (\d+) (\d+) (\d+) (\d+)\s*$",
                                text, re.M)]
    isr = [IsrRow(g[0], int(g[1]), int(g[2]), int(g[3]) / 10, int(g[4]) / 10, int(g[5]))
           for g in re.findall(r"^BENCH isr (\S+) (\d+) (\d+) (\d+) (\d+) (\d+)\s*$", text, re.M)]
    skipped = [(g[0], int(g[1]), g[2].strip())
               for g in re.findall(r"^BENCH skip (\S+) (\d+)(.*)$", text, re.M)]
    checks = {int(k): d for k, d in re.findall(r"^BENCH check adaline-q31 (\d+) ([0-9a-f]{8})\s*$",
                                               text, re.M)}
    return Bench(cal, harness, parts, rows, isr, skipped,
                 int(m.group(1)) / 100 if m else 0.0, int(m.group(2)) if m else 0, checks)


def find_nlms_check(explicit: str | None = None) -> str | None:
    """The host's plumb-nlms-check (tests/board/nlms_check_host.c), if built."""
    for c in [explicit, os.environ.get("PLUMB_NLMS_CHECK"),
              os.path.join(ROOT, "build", "host-release", "tests", "plumb-nlms-check"),
              os.path.join(ROOT, "build", "host-debug", "tests", "plumb-nlms-check")]:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    return None


def host_checks(binary: str, ks) -> dict:
    """The host's digests for the same check (the C twins of the M4 kernels)."""
    out = subprocess.run([binary, *map(str, ks)], capture_output=True, text=True, check=True,
                         timeout=120).stdout
    return {int(k): d for k, d in re.findall(r"BENCH check adaline-q31 (\d+) ([0-9a-f]{8})", out)}


def check_failures(b: Bench, host: dict) -> list:
    """The board's NLMS kernels must give the host's bits."""
    return [f"adaline-q31 NLMS check K={k}: board {d} != host {host.get(k)} (the Cortex-M4 "
            "kernels and their C twins differ)" for k, d in sorted(b.checks.items())
            if host.get(k) != d]


COMPANION = "+companion"  # whole-ISR rows of a window estimator with the companion ekf


def isr_cpi(b: Bench, r: "IsrRow") -> float:
    """The CPI a whole-ISR row's cycles are estimated with: its estimator
    row's; for a +companion row the larger of the window estimator's and
    the ekf's (0 when the rows are missing)."""
    def cpi(name):
        return next((x.cpi for x in b.rows if x.name == name and x.k == r.k), 0.0)
    if r.name.endswith(COMPANION):
        base, ekf = cpi(r.name[:-len(COMPANION)]), cpi("ekf")
        return max(base, ekf) if base and ekf else 0.0
    return cpi(r.name)


def failures(b: Bench) -> list:
    """What the bench refuses: spikes, measurements above the model, and a
    row above its worst-case target (TARGETS)."""
    out = []
    for r in b.rows:
        t = TARGETS.get(r.name)
        if t is not None and r.max > t:
            out.append(f"{r.name} K={r.k}: max {r.max:.0f} instructions (call {r.max_at}) > "
                       f"the worst-case target {t}")
        if r.max > SPIKE * r.mean:
            out.append(f"{r.name} K={r.k}: max {r.max:.0f} > {SPIKE} x mean {r.mean:.0f} "
                       f"(call {r.max_at} of {r.n}): a spike")
        if r.cycles > r.bound:
            out.append(f"{r.name} K={r.k}: max {r.max:.0f} x CPI {r.cpi} = {r.cycles:.0f} cycles "
                       f"> the cost model's {r.bound} (refit firmware/src/cost.c)")
    for r in b.isr:
        if r.max > SPIKE * r.mean:
            out.append(f"ISR {r.name} K={r.k}: max {r.max:.0f} > {SPIKE} x mean {r.mean:.0f}")
        cpi = isr_cpi(b, r)
        if cpi and r.max * cpi > r.bound:
            out.append(f"ISR {r.name} K={r.k}: {r.max * cpi:.0f} cycles > the model's {r.bound}")
    if not b.rows:
        out.append("no rows measured")
    return out


def _pct(cycles: float, rate: int) -> str:
    return f"{100.0 * cycles * rate / SYSCLK_HZ:.1f}"


def table(b: Bench) -> str:
    half = {r: SYSCLK_HZ / r / 2 for r in RATES_HZ}
    has_isr = bool(b.isr)
    has_target = any(r.name in TARGETS for r in b.rows)
    head = ("| estimator | K | mean | max | max/mean | M4 cycles | % of 1 kHz | % of 4 kHz "
            "| model bound | fits 4 kHz |" + (" ISR mean | ISR max |" if has_isr else "")
            + (" target (max) |" if has_target else ""))
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    isr = {(r.name, r.k): r for r in b.isr}
    for r in b.rows:
        fits = r.bound + b.overhead <= half[4000]
        line = (f"| {r.name} | {r.k} | {r.mean:.0f} | {r.max:.0f} | {r.spike:.3f} | "
                f"{r.cycles:.0f} | {_pct(r.cycles, 1000)} | {_pct(r.cycles, 4000)} | "
                f"{r.bound} | {'yes' if fits else 'no'} |")
        if has_isr:
            i = isr.get((r.name, r.k))
            line += f" {i.mean:.0f} | {i.max:.0f} |" if i else " - | - |"
        if has_target:
            t = TARGETS.get(r.name)
            line += (f" {t}{' over' if r.max > t else ''} |" if t else " - |")
        lines.append(line)
    extra = [r for r in b.isr if (r.name, r.k) not in {(x.name, x.k) for x in b.rows}]
    if extra:  # whole-ISR rows with no estimator row: the companion ekf beside one
        lines += ["", "| whole ISR | K | ISR mean | ISR max | max/mean | M4 cycles | "
                  "% of 1 kHz | % of 4 kHz | model bound |", "|" + "---|" * 9]
        for r in extra:
            cyc = r.max * isr_cpi(b, r)
            lines.append(f"| {r.name} | {r.k} | {r.mean:.0f} | {r.max:.0f} | "
                         f"{r.max / r.mean if r.mean > 0 else float('inf'):.3f} | {cyc:.0f} | "
                         f"{_pct(cyc, 1000)} | {_pct(cyc, 4000)} | {r.bound} |")
    cpis = sorted({(r.cpi, r.name.split("+")[0]) for r in b.rows})
    by_cpi: dict = {}
    for c, n in cpis:
        by_cpi.setdefault(c, []).append(n)
    lines += [
        "",
        "Instructions per `_step` call (mean, max) over N = max(2K, 256) calls, each timed "
        f"(QEMU -icount; harness {b.harness:.1f} subtracted). M4 cycles = max x CPI: "
        + "; ".join(f"{c:g} for {', '.join(ns)}" for c, ns in sorted(by_cpi.items()))
        + " (Cortex-M4 TRM timings of the dominant loops, firmware/include/plumb/cost.h). "
        f"Shares of the period at 168 MHz. Model bound: cost.h's step bound (cycles, safety "
        f"{b.safety:g} included); 'fits 4 kHz': bound + {b.overhead} cycles of ISR overhead "
        f"<= half the 4 kHz period ({half[4000]:.0f} cycles), what the parameter check "
        f"asks. Every row: max <= {SPIKE} x mean and max x CPI <= bound."
        + (" Whole-ISR rows (plumb_app_process per sample; +companion: a window estimator "
           "with retune and step_restart, the companion ekf armed beside it): M4 cycles = "
           "max x the larger CPI of the estimator and the ekf; model bound: "
           "plumb_cost_isr_cycles_with." if extra else "")]
    if has_target:
        over = [f"{r.name} K={r.k} {r.max:.0f}" for r in b.rows
                if r.name in TARGETS and r.max > TARGETS[r.name]]
        lines.append("Targets (worst-case instructions per call): "
                     + ", ".join(f"{n} <= {t}" for n, t in TARGETS.items())
                     + (f"; over: {', '.join(over)}." if over else "; every row within."))
    for name, k, why in b.skipped:
        lines.append(f"Not measured: {name} at K = {k}{(' (' + why + ')') if why else ''}.")
    lines += ["Reference (issue 4, CMSIS-DSP, single output, 64 taps): "
              + ", ".join(f"{k} {v}" for k, v in CMSIS.items()) + ".",
              "Building blocks (mean): " + ", ".join(f"{k} {v}" for k, v in b.parts.items())
              + f"; calibration {b.cal:.3f} instructions per SysTick tick (168 MHz)."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-isr-bench", description=__doc__.split("\n\n")[0],
                                 epilog="exit status: 0 within budget, 1 a spike, a row above "
                                        "the cost model or above its target, 3 could not run; about 30 s",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--elf", default=DEFAULT_ELF, help="the benchmark image")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds (default 600)")
    ap.add_argument("--nlms-check", metavar="BIN", help="the host's plumb-nlms-check (default: "
                    "build/host-release or host-debug; the check is skipped without one)")
    from .busio import add_version
    add_version(ap)
    a = ap.parse_args(argv)
    try:
        b = run(a.elf, a.timeout)
    except (FileNotFoundError, RuntimeError, TimeoutError, AttributeError) as e:
        print(f"plumb-isr-bench: {e}", file=sys.stderr)
        return 3
    print(table(b))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"rows": [asdict(r) for r in b.rows], "isr": [asdict(r) for r in b.isr],
                       "calibration": b.cal, "harness": b.harness}, f, indent=1)
    bad = failures(b)
    nc = find_nlms_check(a.nlms_check)
    if nc and b.checks:
        bad += check_failures(b, host_checks(nc, sorted(b.checks)))
        print(f"NLMS kernels (K = {', '.join(map(str, sorted(b.checks)))}): "
              + ("bit-identical to the host's C twins." if not any("NLMS" in m for m in bad)
                 else "DIFFER from the host's C twins."))
    for m in bad:
        print(f"plumb-isr-bench: FAIL {m}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
