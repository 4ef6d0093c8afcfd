"""Instructions per sample of the sample ISR on the Cortex-M4, per
estimator and variant, at K = 64 and K = 256, counted deterministically in
QEMU and printed against the targets of issue 4.

    plumb-isr-bench [--elf build/board-qemu/plumb-isr-bench.elf] [--markdown]

The image (hal/stm32f4/bench_main.c, the same sources and flags as
plumb.elf) runs under ``-icount shift=0,sleep=off`` (one instruction per
virtual nanosecond) and reads SysTick around batches of calls; the
calibration line gives instructions per SysTick tick. "step" is the
estimator's ``_step`` alone, "ISR" the whole ``plumb_app_sample_isr()``.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

from .hostsim import ROOT
from .qemu import QEMU

DEFAULT_ELF = os.path.join(ROOT, "build", "board-qemu", "plumb-isr-bench.elf")

# CMSIS-DSP's single-output NLMS, 64 taps, block size 1, -O2, counted the
# same way (figures given in issue 4, not measured here).
CMSIS = {"arm_lms_norm_f32": 867, "arm_lms_norm_q31": 1690, "arm_lms_norm_q15": 920}
# (name, K) -> (target, why)
TARGETS = {
    ("adaline+train", 64): (1730, "2.0 x arm_lms_norm_f32"),
    ("adaline-q31+train", 64): (3380, "2.0 x arm_lms_norm_q31"),
    ("adaline", 64): (700, "frozen ADALINE, float32"),
    ("lsq", 64): (700, "least squares, float32"),
    ("adaline-q31", 64): (900, "frozen ADALINE, Q31"),
    ("lsq-q31", 64): (900, "least squares, Q31"),
}
for k in (64, 256):
    for n in ("kf", "kf+steady", "kf-q31", "kf-q31+steady"):
        TARGETS[(n, k)] = (250, "Kalman filter step")


def run(elf: str, timeout: float = 300.0) -> tuple[float, dict, list]:
    """Boot the image; returns (insn per tick, parts, [(name, K, step, isr)])."""
    if shutil.which(QEMU) is None:
        raise FileNotFoundError(f"{QEMU} not found (apt-get install qemu-system-arm)")
    if not os.path.exists(elf):
        raise FileNotFoundError(f"{elf}: build it with cmake --preset board-qemu && "
                                "cmake --build build/board-qemu")
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "console.txt")
        p = subprocess.Popen([QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                              "-icount", "shift=0,sleep=off", "-kernel", elf,
                              "-serial", "null", "-serial", f"file:{out}"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + timeout
        text = ""
        try:
            while "BENCH DONE" not in text:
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
    cal = float(re.search(r"BENCH calibration ([0-9.]+)", text).group(1))
    parts = {m[0]: int(m[1]) for m in re.findall(r"(\w+(?:\(\d+\))?) (\d+)",
                                                 re.search(r"BENCH part (.*)", text).group(1))}
    rows = [(m[0], int(m[1]), int(m[2]), int(m[3]))
            for m in re.findall(r"^BENCH ([a-z0-9+-]+) (\d+) (\d+) (\d+)\s*$", text, re.M)]
    return cal, parts, rows


def table(cal: float, parts: dict, rows: list) -> str:
    lines = ["| estimator | K | step (instructions) | ISR (instructions) | target (step) | meets |",
             "|---|---|---|---|---|---|"]
    for name, k, step, isr in rows:
        t = TARGETS.get((name, k))
        lines.append(f"| {name} | {k} | {step} | {isr} | "
                     + (f"<= {t[0]} ({t[1]}) | {'yes' if step <= t[0] else 'NO'} |" if t else "- | - |"))
    lines += ["", "Reference (issue 4, CMSIS-DSP, single output, 64 taps): "
              + ", ".join(f"{k} {v}" for k, v in CMSIS.items()) + ".",
              "Building blocks: " + ", ".join(f"{k} {v}" for k, v in parts.items())
              + f"; calibration {cal:.3f} instructions per SysTick tick (168 MHz)."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-isr-bench", description=__doc__.split("\n\n")[0],
                                 epilog="example: plumb-isr-bench  (about 20 s)")
    ap.add_argument("--elf", default=DEFAULT_ELF, help="the benchmark image")
    a = ap.parse_args(argv)
    try:
        cal, parts, rows = run(a.elf)
    except (FileNotFoundError, RuntimeError, TimeoutError) as e:
        print(f"plumb-isr-bench: {e}", file=sys.stderr)
        return 1
    print(table(cal, parts, rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
