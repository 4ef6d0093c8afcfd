"""Run plumb-hostsim offline from Python."""
from __future__ import annotations

import os
import shutil
import subprocess

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def find_hostsim(explicit: str | None = None) -> str:
    """--hostsim, $PLUMB_HOSTSIM, the release build, the debug build, PATH."""
    cands = [explicit, os.environ.get("PLUMB_HOSTSIM"),
             os.path.join(ROOT, "build", "host-release", "plumb-hostsim"),
             os.path.join(ROOT, "build", "host-debug", "plumb-hostsim"),
             shutil.which("plumb-hostsim")]
    for c in cands:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    raise FileNotFoundError("plumb-hostsim not found: build it (cmake --preset host-release && "
                            "cmake --build --preset host-release) or pass --hostsim")


def run_offline(hostsim: str, inp: str, out: str, estimator: str, omega_hz: float,
                sigma: float, stats: bool = False, **opts) -> str:
    """Run one estimator; returns stderr (the --stats text). Raises on failure."""
    cmd = [hostsim, "offline", "--input", inp, "--output", out, "--estimator", estimator,
           "--omega-hz", repr(omega_hz), "--sigma", repr(sigma)]
    for k, v in opts.items():
        if v is None or v is False:
            continue
        flag = "--" + k.replace("_", "-")
        cmd += [flag] if v is True else [flag, str(v)]
    if stats:
        cmd.append("--stats")
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr.strip()}")
    return p.stderr
